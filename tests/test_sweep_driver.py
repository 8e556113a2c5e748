"""The one Ray driver (:func:`fdm_explorer.sweeps.execute.drive`) on an in-process stand-in
for Ray: dependencies (a job after the one it starts from), retries up to the limit, a job
left out when the job it waits on fails, the CPUs and names each task asks for, and the
tasks in flight cancelled on Ctrl-C. The real-Ray runs are in test_transfer_ray.py and
test_sweep_faults.py."""

from __future__ import annotations

from typing import Any

import pytest

from fdm_explorer.sweeps import execute


class FakeRay:
    """``ray.remote``/``options``/``wait``/``get``/``cancel``, run in this process: a task
    runs when ``get`` asks for its result; ``wait`` hands back the oldest in flight.
    ``wrap``: the exception class a task's error arrives in (Ray's ``RayTaskError``)."""

    def __init__(self, wrap: type[Exception] | None = None) -> None:
        self.calls: list[tuple[dict[str, Any], tuple[Any, ...]]] = []
        self.pending: dict[object, tuple[Any, tuple[Any, ...]]] = {}
        self.cancelled: list[object] = []
        self.wrap = wrap

    def remote(self, **_: Any) -> Any:
        fake = self

        class Remote:
            def __init__(self, fn: Any) -> None:
                self.fn = fn

            def options(self, **opts: Any) -> Any:
                fn = self.fn

                class Bound:
                    def remote(self, *args: Any) -> object:
                        ref = object()
                        fake.pending[ref] = (fn, args)
                        fake.calls.append((opts, args))
                        return ref

                return Bound()

        return Remote

    def wait(self, refs: list[object], num_returns: int, timeout: float) -> tuple[list, list]:
        return refs[:num_returns], refs[num_returns:]

    def get(self, ref: object) -> Any:
        fn, args = self.pending.pop(ref)
        try:
            return fn(*args)
        except Exception as exc:
            if self.wrap is None:
                raise
            raise self.wrap(exc) from exc

    def cancel(self, ref: object, force: bool = False) -> None:
        self.cancelled.append(ref)


class Cause(Exception):
    def __init__(self, cause: BaseException) -> None:
        super().__init__(str(cause))
        self.cause = cause


def test_a_job_runs_after_the_one_it_waits_on_and_is_left_out_when_that_fails():
    order: list[str] = []
    flaky = {"b": 1}  # b fails once, then succeeds

    def job(name: str) -> str:
        order.append(name)
        if name == "x" or flaky.get(name, 0) > 0:
            flaky[name] = flaky.get(name, 0) - 1
            raise RuntimeError(f"{name} broke")
        return name.upper()

    done: dict[str, str] = {}
    failures: list[tuple[str, int, bool]] = []
    ray = FakeRay()
    skipped = execute.drive(
        ray,
        job,
        {"a": ("a",), "d": ("d",), "b": ("b",), "x": ("x",), "y": ("y",), "z": ("z",)},
        retries=1,
        done=lambda k, r: done.__setitem__(k, r),
        failed=lambda k, exc, n, final: failures.append((k, n, final)),
        cpus={"a": 2},
        names={k: f"job-{k}" for k in "adbxyz"},
        after={"d": "a", "y": "x", "z": "y"},
    )
    assert done == {"a": "A", "b": "B", "d": "D"}
    assert order.index("d") > order.index("a")  # the fine-tune after its start
    assert failures == [("b", 1, False), ("x", 1, False), ("x", 2, True)]
    assert skipped == ["y", "z"]  # waiting (directly or not) on x, which failed for good
    assert "y" not in order and "z" not in order
    opts = {args[0]: o for o, args in ray.calls}
    assert opts["a"] == {"num_cpus": 2, "name": "job-a"} and opts["b"]["num_cpus"] == 1


def test_ctrl_c_cancels_the_tasks_in_flight():
    ray = FakeRay()

    def job(name: str) -> str:
        if name == "a":
            raise KeyboardInterrupt
        return name

    with pytest.raises(KeyboardInterrupt):
        execute.drive(
            ray,
            job,
            {"a": ("a",), "b": ("b",)},
            retries=0,
            done=lambda k, r: None,
            failed=lambda k, exc, n, final: None,
        )
    assert len(ray.cancelled) == 1  # b, still in flight when a was interrupted


def test_ray_map_names_the_failed_task_and_the_ones_left_out(monkeypatch):
    ray = FakeRay(wrap=Cause)
    ray.init = lambda **kw: None  # type: ignore[attr-defined]
    ray.shutdown = lambda: None  # type: ignore[attr-defined]
    ray.cluster_resources = lambda: {"CPU": 2}  # type: ignore[attr-defined]
    monkeypatch.setattr(execute, "require", lambda name: ray)

    def job(kind: str) -> str:
        if kind == "fail":
            raise RuntimeError("no")
        return kind

    got: dict[int, str] = {}
    logs: list[str] = []
    with pytest.raises(RuntimeError) as exc:
        execute.ray_map(
            job,
            [("ok",), ("ok",), ("fail",), ("ok",)],
            address=None,
            cpus=2,
            retries=1,
            done=got.__setitem__,
            log=logs.append,
            after=[None, 0, None, 2],
        )
    assert got == {0: "ok", 1: "ok"}
    assert logs == ["task 3: attempt 1 failed (RuntimeError: no); retrying"]
    assert str(exc.value) == (
        "2 task(s) failed after 2 attempt(s): task 3: RuntimeError: no; "
        "task 4: not run (task 3 failed)"
    )
