"""rcnav.compile_cache: the command line's JAX compilation cache, and the user's settings win."""

from __future__ import annotations

import os

import pytest

from rcnav.compile_cache import CACHE_DIR, EVERY_PROGRAM, enable_compile_cache


@pytest.fixture
def clean_env(monkeypatch, tmp_path):
    for name in (CACHE_DIR, *EVERY_PROGRAM):
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    return tmp_path


def test_default_folder_and_every_program_cached(clean_env):
    assert enable_compile_cache() == str(clean_env / "xdg" / "rcnav" / "jax")
    assert (clean_env / "xdg" / "rcnav" / "jax").is_dir()
    assert all(os.environ[name] == value for name, value in EVERY_PROGRAM.items())


def test_the_users_settings_win(clean_env, monkeypatch):
    monkeypatch.setenv(CACHE_DIR, str(clean_env / "mine"))
    monkeypatch.setenv("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "2")
    assert enable_compile_cache() == str(clean_env / "mine")
    assert os.environ["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"] == "2"
    assert not (clean_env / "xdg").exists()
    monkeypatch.setenv(CACHE_DIR, "")                       # emptied: no cache
    assert enable_compile_cache() is None and os.environ[CACHE_DIR] == ""


def test_a_folder_that_cannot_be_made_leaves_it_off(clean_env, monkeypatch):
    (clean_env / "xdg").write_text("a file, not a folder")
    assert enable_compile_cache() is None
    assert CACHE_DIR not in os.environ
