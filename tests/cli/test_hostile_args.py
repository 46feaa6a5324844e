"""Hostile command-line input (issue 22): numbers written in ways Python's int() and float()
take but a person does not mean (items 19), and class names that would reach the terminal
raw (item 15)."""

import argparse

import pytest

from vplnet.cli import main
from vplnet.cli._types import frame_size, int_list, port, positive, rect, seconds


# -- item 19: --rect (and every integer option) takes ASCII digits only ------------------
@pytest.mark.parametrize("text,bad", [
    ("1_0,0,5,5", "1_0"),              # int() reads it as 10
    ("10,0,5,5_0", "5_0"),
    ("\uff11\uff10,0,5,5", "\uff11\uff10"),  # full-width digits: int() reads 10
    ("10,0,\u0665,5", "\u0665"),       # an Arabic-Indic five
])
def test_a_pixel_rect_with_underscores_or_non_ascii_digits_is_refused(text, bad):
    with pytest.raises(argparse.ArgumentTypeError,
                       match=f"{text!r}: {bad!r} is not a whole number of pixels"):
        rect(text)


@pytest.mark.parametrize("text,bad", [
    ("0.1_0,0.0,0.5,0.5", "0.1_0"),
    ("0.0,0.0,\uff10.5,0.5", "\uff10.5"),
])
def test_a_fraction_rect_with_underscores_or_non_ascii_digits_is_refused(text, bad):
    with pytest.raises(argparse.ArgumentTypeError,
                       match=f"{text!r}: {bad!r} is not a fraction in"):
        rect(text)


def test_plain_rects_still_parse():
    assert rect("10,0,5,5") == (10, 0, 5, 5)
    assert rect(" 10, 0 ,5,5 ") == (10, 0, 5, 5)
    assert rect("0.1,0.0,0.5,0.5") == (0.1, 0.0, 0.5, 0.5)


@pytest.mark.parametrize("parse,text", [
    (port, "8_080"), (port, "\uff18\uff10"), (positive, "1_0"), (int_list, "1-1_0"),
    (frame_size, "1_62x118"), (frame_size, "\uff11\uff16\uff12x118"), (seconds, "1_0"),
    (seconds, "\uff11"),
])
def test_other_number_options_refuse_underscores_and_non_ascii_digits(parse, text):
    with pytest.raises(argparse.ArgumentTypeError, match=repr(text)):
        parse(text)


def test_the_command_line_refuses_an_underscored_rect_in_one_line(tmp_path, capsys):
    code = main(["collect", "--source", "sim", "--out", str(tmp_path / "s"),
                 "--rect", "1_0,0,5,5", "--max-frames", "1"])
    err = capsys.readouterr().err
    assert code == 2 and "'1_0' is not a whole number of pixels" in err, err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "s").exists()
