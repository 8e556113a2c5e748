"""The best-model rule (fdm_explorer.learning.selection) on rigged evaluation sequences."""

from __future__ import annotations

from pathlib import Path

from fdm_explorer.learning.run_files import load_run_config
from fdm_explorer.learning.selection import replaces
from fdm_explorer.learning.settings import TrainConfig, write_config

N = 200


def ev(t: int, successes: int, mar: float, capture: int | None = None) -> dict:
    c = successes if capture is None else capture
    return {
        "timesteps": t,
        "episodes": N,
        "tracking_success_rate": successes / N,
        "capture_rate": c / N,
        "mar": mar,
    }


def pick(history: list[dict], alpha: float = 0.05, select_on: str = "tracking") -> int:
    """The timesteps of the evaluation a run keeps, fed ``history`` one by one."""
    best, seen = None, []
    for e in history:
        if replaces(e, best, seen, select_on, alpha, N):
            best = e
        seen.append(e)
    return best["timesteps"]


def test_noise_in_tracking_does_not_keep_the_early_evaluation():
    # the clip run of issue 26: 1.5 % tracking at 20 k steps, then 0 % with MAR rising
    history = [ev(20_000, 3, -2.3)] + [
        ev(t, 0, m) for t, m in [(40_000, -1.6), (100_000, -0.8), (300_000, -0.03)]
    ]
    assert pick(history, alpha=0.0) == 20_000  # the plain order keeps the noise
    assert pick(history) == 300_000


def test_a_measured_gain_in_tracking_wins_over_mar():
    history = [ev(50_000, 10, -0.1), ev(100_000, 150, -0.5)]
    assert pick(history) == 100_000


def test_a_measured_loss_in_tracking_never_wins_on_mar():
    history = [ev(50_000, 190, -0.5), ev(100_000, 150, 0.5)]
    assert pick(history) == 50_000


def test_small_losses_do_not_add_up_past_the_best_rate_seen():
    # 194 is within noise of 198 (it may win on MAR), 186 is below 198 though within
    # noise of 194: it must not win
    history = [ev(1, 198, -0.2), ev(2, 194, -0.1), ev(3, 186, 0.0)]
    assert pick(history[:2]) == 2
    assert pick(history) == 2


def test_other_orders_keep_their_key_order():
    history = [ev(1, 3, -2.3), ev(2, 0, -0.03)]
    assert pick(history, select_on="mar") == 2
    assert pick(history, select_on="hold") == 1  # not a rate: the plain order


def test_the_rule_is_recorded_and_a_run_from_before_it_keeps_the_plain_order(tmp_path: Path):
    cfg = TrainConfig(select_alpha=0.01)
    write_config(cfg, tmp_path / "config.toml")
    assert "select_alpha = 0.01" in (tmp_path / "config.toml").read_text()
    assert load_run_config(tmp_path).select_alpha == 0.01
    old = "\n".join(
        line
        for line in (tmp_path / "config.toml").read_text().splitlines()
        if not line.startswith("select_alpha")
    )
    (tmp_path / "config.toml").write_text(old)
    assert load_run_config(tmp_path).select_alpha == 0.0
