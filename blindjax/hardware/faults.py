"""How a hardware trial can end other than by its loop: the reasons and their exceptions.

A trial that started and ended on a fault is a result: the runner stores its row with
`failure = "hardware_<reason>"` (`HARDWARE_FAILURES`). A refused pre-flight is not a trial:
nothing moved and no row is written, so the job runs again once the cell is fixed.

Reasons (`FAULT_REASONS`):
  protective_stop, emergency_stop   the controller reports one (safety_status_bits)
  connection_lost                   the RTDE connection dropped (nothing more is sent)
  watchdog                          no new sample within `RTDEConfig.watchdog_s`
  program_stopped                   the control script stopped under a motion (the
                                    controller's watchdog, the pendant's stop)
  nan                               a non-finite signal
  timeout                           a motion ran past `RTDEConfig.edge_timeout_s`
  retract_contact                   the observer fired during a retract (a new contact)
  path_refused                      the planner's path breaks a limit (nothing was sent)
  interrupted, terminated           SIGINT (Ctrl-C) or SIGTERM
  error                             an exception in blindjax while a motion may have run
"""

from __future__ import annotations

import signal

FAULT_REASONS = ("protective_stop", "emergency_stop", "connection_lost", "watchdog",
                 "program_stopped", "nan", "timeout", "retract_contact", "path_refused",
                 "interrupted", "terminated", "error")
HARDWARE_FAILURES = tuple(f"hardware_{r}" for r in FAULT_REASONS)
"""The trial table's `failure` values of a trial that ended on a fault."""


class HardwareFault(RuntimeError):
    """The trial ended on a fault. reason: one of FAULT_REASONS; stop: what the backend did to
    stop the arm (`StopReport.sentence()`); log_dir: the trial's signal log."""

    def __init__(self, reason: str, message: str, stop: str = "", log_dir=None):
        if reason not in FAULT_REASONS:
            raise ValueError(f"fault reason {reason!r} is not one of {FAULT_REASONS}")
        text = f"{reason}: {message}" + (f"; {stop}" if stop else "")
        super().__init__(text + (f" (signal log: {log_dir})" if log_dir else ""))
        self.reason, self.message, self.stop, self.log_dir = reason, message, stop, log_dir


class PathRefused(ValueError):
    """A path outside the joint or workspace limits, or not starting where the arm stands;
    nothing was sent."""

    reason = "path_refused"


class PreflightRefused(RuntimeError):
    """The controller is not in a state to move (or not set up as the scene declares); no
    motion command was sent. checks: the failed checks, each a sentence."""

    def __init__(self, host: str, checks: list[str]):
        super().__init__(f"pre-flight refused the controller at {host}: " + "; ".join(checks))
        self.host, self.checks = host, list(checks)


class Interrupted(KeyboardInterrupt):
    """SIGINT or SIGTERM during a hardware trial (`stop_on_signals`). reason: interrupted or
    terminated; signum: the signal. A KeyboardInterrupt, so that whatever treats Ctrl-C
    treats both; the runner records the trial, then exits with 128 + signum."""

    def __init__(self, signum: int):
        self.signum = int(signum)
        self.reason = "terminated" if signum == signal.SIGTERM else "interrupted"
        super().__init__(f"{signal.Signals(signum).name}: the trial was {self.reason}")


__all__ = ["FAULT_REASONS", "HARDWARE_FAILURES", "HardwareFault", "Interrupted", "PathRefused",
           "PreflightRefused"]
