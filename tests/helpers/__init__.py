"""What several test files share: random SPH states, the extreme cases, image comparison, a
virtual screen. The tests import them as ``helpers.NAME`` (tests/ is on the path)."""
