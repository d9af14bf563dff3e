"""Safety supervisor: pre-flight checks of a run and runtime detectors inside the control loop."""
