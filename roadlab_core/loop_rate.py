"""The rig loop's rate: the paper's 1 kHz, the one value every process agrees on."""

LOOP_RATE_HZ = 1000.0  # control loop, reference sampling and run recording [Hz]
LOOP_DT_S = 1.0 / LOOP_RATE_HZ  # one tick [s]
