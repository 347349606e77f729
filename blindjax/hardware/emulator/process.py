"""The emulator in a child process (`EmulatorProcess`), driven over a pipe."""

from __future__ import annotations

from blindjax.hardware.emulator.config import DEFAULT_CONFIG, FAULTS, EmulatorConfig
from blindjax.hardware.emulator.controller import ControllerEmulator


def _serve_process(config, boxes, conn):
    try:
        emu = ControllerEmulator(config, boxes=boxes).start()
    except Exception as err:  # reported to the parent, which raises it
        conn.send(("error", f"{type(err).__name__}: {err}"))
        conn.close()
        return
    conn.send(("ready", None))
    try:
        while True:
            if not conn.poll(0.5):
                continue
            op, arg = conn.recv()
            if op == "stop":
                break
            if op == "inject":
                emu.inject(arg)
                conn.send(None)
            elif op == "report":
                try:
                    emu.report(**arg)
                    conn.send(None)
                except ValueError as err:
                    conn.send(err)
            elif op == "get":
                conn.send(emu.snapshot())
    except (EOFError, OSError):
        pass
    finally:
        emu.stop()
        conn.close()


class EmulatorProcess:
    """The emulator in a child process. ur-rtde's Python bindings hold the GIL while they block
    (its constructors wait for the controller's answers), so an emulator sharing the client's
    interpreter would deadlock (measured: the constructor never returned). Use as a context
    manager; `inject(fault)`, `report(**values)`, `snapshot()` -> {commands, events, dashboard,
    script, in_contact, q, qd, t, runtime_state, watchdog_s, dropped}. A failed start (a port
    in use) raises its error here."""

    def __init__(self, config: EmulatorConfig = DEFAULT_CONFIG, boxes=(), start_timeout_s: float = 60.0):
        import multiprocessing as mp

        ctx = mp.get_context("spawn")
        self.config = config
        self._conn, child = ctx.Pipe()
        self._proc = ctx.Process(target=_serve_process, args=(config, list(boxes), child), daemon=True)
        self._timeout = start_timeout_s

    def start(self) -> EmulatorProcess:
        self._proc.start()
        if not self._conn.poll(self._timeout):
            self.stop()
            raise TimeoutError(f"the controller emulator did not start within {self._timeout} s")
        try:
            status, message = self._conn.recv()
        except EOFError:
            self._proc.join(timeout=5.0)
            raise RuntimeError(f"the controller emulator's process ended before it started "
                               f"(exit code {self._proc.exitcode}; a script that starts it needs "
                               f"an `if __name__ == '__main__':` guard)") from None
        if status == "error":
            self._proc.join(timeout=5.0)
            raise RuntimeError(f"the controller emulator on {self.config.host} did not start: {message}")
        return self

    def _ask(self, op, arg=None, timeout=10.0):
        self._conn.send((op, arg))
        if not self._conn.poll(timeout):
            raise TimeoutError(f"the controller emulator did not answer {op!r} within {timeout} s")
        answer = self._conn.recv()
        if isinstance(answer, Exception):
            raise answer
        return answer

    def inject(self, fault: str):
        if fault not in FAULTS:
            raise ValueError(f"fault {fault!r} is not one of {FAULTS}")
        self._ask("inject", fault)

    def report(self, **values):
        self._ask("report", values)

    def snapshot(self) -> dict:
        return self._ask("get")

    def stop(self):
        if self._proc.is_alive():
            try:
                self._conn.send(("stop", None))
            except OSError:
                pass
            self._proc.join(timeout=5.0)
            if self._proc.is_alive():
                self._proc.kill()
                self._proc.join(timeout=2.0)

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()
