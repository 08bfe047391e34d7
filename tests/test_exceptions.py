"""Error messages (unit tests): one printable line, whatever the values."""

from __future__ import annotations

import pickle
import unicodedata

import pytest
from hypothesis import given
from hypothesis import strategies as st

from trajscale import ConfigError, RobotModelError
from trajscale.exceptions import MAX_MESSAGE_CHARS, one_line


def test_control_characters_are_escaped_and_the_rest_kept():
    exc = ConfigError(
        "bad\n\x1b[2J value",
        key="robot.limits.a\tb\x1b[31m",
        source="dir\\conf\u2028ig.yaml",
        line=3,
        hint="use\rsomething \u202eelse, caf\u00e9",
    )
    assert str(exc) == (
        "dir\\conf\\u2028ig.yaml:3: robot.limits.a\\tb\\x1b[31m: bad\\n\\x1b[2J "
        "value (use\\rsomething \\u202eelse, caf\u00e9)"
    )
    assert exc.message == "bad\n\x1b[2J value"  # the raw value stays for code
    again = pickle.loads(pickle.dumps(exc))
    assert str(again) == str(exc) and again.key == exc.key


@pytest.mark.slow
@given(st.text(), st.text(), st.text())
def test_any_message_key_and_hint_print_as_one_line(message, key, hint):
    text = str(RobotModelError(message, key=key or None, hint=hint or None))
    # Printable, but for spaces of other widths (harmless, kept).
    assert all(c.isprintable() or unicodedata.category(c) == "Zs" for c in text)
    assert len(text.splitlines()) <= 1
    assert one_line(text) == text  # escaping is idempotent on its output


def test_a_value_quoted_in_full_is_cut():
    exc = ConfigError(f"expected a list, got {list(range(100_000))!r}", key="path")
    assert len(str(exc)) < MAX_MESSAGE_CHARS + 100 and "characters cut" in str(exc)
