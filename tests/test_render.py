"""render_mode="rgb_array" / "human" (fdm_explorer.envs.render): frames of the map with
both aircraft, their trails and the metrics; Gymnasium's RecordVideo writes an MP4."""

from __future__ import annotations

import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest

import fdm_explorer
from fdm_explorer.config import load_scenario
from fdm_explorer.envs.render import HEIGHT, TARGET_COLOUR, UCAV_COLOUR, WIDTH


def short(seconds: float = 8.0):
    return load_scenario("explorer").replace(episode={"duration_s": seconds})


def colour_pixels(frame: np.ndarray, colour: tuple[int, int, int]) -> int:
    return int(np.count_nonzero((frame == np.array(colour, np.uint8)).all(axis=2)))


def test_metadata_lists_the_render_modes():
    env = gym.make(fdm_explorer.ENV_ID)
    assert set(env.metadata["render_modes"]) == {"rgb_array", "human"}
    assert env.metadata["render_fps"] > 0


def test_rgb_array_frames_show_both_aircraft_and_their_trails():
    env = gym.make(fdm_explorer.ENV_ID, scenario=short(), render_mode="rgb_array")
    env.reset(seed=1)
    first = env.render()
    assert first.shape == (HEIGHT, WIDTH, 3) and first.dtype == np.uint8
    for _ in range(15):
        env.step(env.action_space.sample())
    later = env.render()
    # both aircraft are drawn, and their trails grow with the episode
    for colour in (UCAV_COLOUR, TARGET_COLOUR):
        assert colour_pixels(first, colour) > 0
        assert colour_pixels(later, colour) > colour_pixels(first, colour)
    # a new episode starts a new picture: the trails are gone
    env.reset(seed=1)
    np.testing.assert_array_equal(env.render(), first)


def test_frames_follow_the_aircraft():
    """Two episodes from other starts give other frames (the picture is the state's)."""
    a = gym.make(fdm_explorer.ENV_ID, scenario=short(), render_mode="rgb_array")
    b = gym.make(fdm_explorer.ENV_ID, scenario=short(), render_mode="rgb_array")
    a.reset(seed=1)
    b.reset(seed=2)
    assert not np.array_equal(a.render(), b.render())


def test_rendering_is_off_without_a_render_mode():
    env = gym.make(fdm_explorer.ENV_ID, scenario=short())
    env.reset(seed=0)
    env.step(env.action_space.sample())
    assert env.unwrapped._view is None  # nothing recorded for a picture
    with pytest.warns(UserWarning, match="render_mode"):
        assert env.render() is None


def test_human_mode_headless_is_one_line_and_runs():
    """Headless (matplotlib's Agg back end) render_mode="human" flies on and says once, in
    one line, that no window is shown."""
    code = (
        "import gymnasium as gym, fdm_explorer\n"
        "from fdm_explorer.config import load_scenario\n"
        "sc = load_scenario('explorer').replace(episode={'duration_s': 4.0})\n"
        "env = gym.make('fdm_explorer/Explorer-v0', scenario=sc, render_mode='human')\n"
        "env.reset(seed=0)\n"
        "done = False\n"
        "while not done:\n"
        "    done = any(env.step(env.action_space.sample())[2:4])\n"
        "assert env.render() is None\n"
        "print('flew')\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        timeout=120,
        env={**__import__("os").environ, "MPLBACKEND": "Agg"},
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "flew"
    lines = [ln for ln in out.stderr.splitlines() if "render_mode='human'" in ln]
    assert len(lines) == 1 and "no window" in lines[0], out.stderr


def test_record_video_writes_a_playable_mp4(tmp_path):
    pytest.importorskip("moviepy", reason="the 'video' extra (moviepy) is not installed")
    import imageio_ffmpeg
    from gymnasium.wrappers import RecordVideo

    env = RecordVideo(
        gym.make(fdm_explorer.ENV_ID, scenario=short(4.0), render_mode="rgb_array"),
        str(tmp_path / "videos"),
        disable_logger=True,
    )
    env.reset(seed=0)
    done = False
    steps = 0
    while not done:
        done = any(env.step(env.action_space.sample())[2:4])
        steps += 1
    env.close()
    videos = sorted((tmp_path / "videos").glob("*.mp4"))
    assert len(videos) == 1
    frames, seconds = imageio_ffmpeg.count_frames_and_secs(str(videos[0]))
    assert frames == steps + 1  # the reset's frame and one a step
    assert seconds > 0
