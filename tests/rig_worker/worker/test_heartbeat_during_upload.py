"""A heartbeat refused while the result is being uploaded (the server ends the lease when it accepts
the result) is expected: no "nothing will be uploaded" warning; before the upload it is one."""

from __future__ import annotations

import logging

from rig_worker.client import LeaseLostError
from rig_worker.lease import Heartbeat, LeaseClock


class _RefusingClient:
    def heartbeat(self, run_id, token, progress, deadline):  # noqa: ANN001, ANN201
        raise LeaseLostError(409, "run 7 is completed", "heartbeat")


def _beat_once(uploading: bool, caplog) -> Heartbeat:  # noqa: ANN001
    hb = Heartbeat(_RefusingClient(), 7, "t", LeaseClock(10.0, 1.0), 0.01, on_failure=lambda _r: None)  # type: ignore[arg-type]
    if uploading:
        hb.uploading.set()
    with caplog.at_level(logging.INFO, logger="roadlab.worker"):
        hb.run()  # the thread's body, here: returns at the refusal
    return hb


def test_refused_while_uploading_is_no_warning(caplog) -> None:  # noqa: ANN001
    hb = _beat_once(True, caplog)
    assert hb.lease_lost.is_set()  # still flagged: the upload path decides what it means
    assert not [r for r in caplog.records if r.levelno >= logging.WARNING]
    assert "while the result is uploaded" in caplog.text and "nothing will be uploaded" not in caplog.text


def test_refused_before_the_upload_warns(caplog) -> None:  # noqa: ANN001
    hb = _beat_once(False, caplog)
    assert hb.lease_lost.is_set() and "nothing will be uploaded" in caplog.text
