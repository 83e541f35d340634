"""cli.name_list: comma lists of known names, each once."""

import argparse

import pytest

from mmam_common.cli import name_list


def test_names_in_order_and_the_word_for_none():
    parse = name_list(("a", "b", "c"), none="none")
    assert parse("c, a") == ("c", "a")
    assert parse("none") == ()


@pytest.mark.parametrize("text", ["", "a,d", "a,a", "none"])
def test_unknown_repeated_or_empty_lists_are_refused(text):
    with pytest.raises(argparse.ArgumentTypeError, match="expected distinct names of a,b,c"):
        name_list(("a", "b", "c"))(text)
