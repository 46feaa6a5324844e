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


# -- item 15: names that are not printable text -------------------------------------------
@pytest.mark.parametrize("label,code", [
    ("ri\u009bght", "U+009B"),   # C1 CSI: a terminal's escape sequence introducer
    ("ri\u202eght", "U+202E"),   # the right-to-left override: "thgir" shown
    ("ri\u2028ght", "U+2028"),   # a line separator: a forged second line
    ("ri\u200bght", "U+200B"),   # a zero-width space: two labels that look the same
])
@pytest.mark.parametrize("option", ["--classes", "--stability"])
def test_collect_refuses_a_label_that_is_not_printable_text(tmp_path, capsys, label, code,
                                                            option):
    extra = (["--classes", f"gesture:{label}"] if option == "--classes" else
             ["--classes", "object:cube", "--stability", f"stable,{label}"])
    task = "gesture" if option == "--classes" else "stability"
    rc = main(["collect", "--source", "sim", "--out", str(tmp_path / "s"), "--max-frames",
               "1", *extra])
    err = capsys.readouterr().err
    assert rc == 2, err
    assert f"{option}: {task}:ri" in err and f"has {code}, not a printable character" in err
    assert label not in err and label[2] not in err  # shown escaped, never raw
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert not (tmp_path / "s").exists()


def test_collect_still_takes_labels_of_any_script(tmp_path, capsys):
    rc = main(["collect", "--source", "sim", "--out", str(tmp_path / "s"), "--max-frames",
               "2", "--classes", "gesture:W\u00fcrfel,object:\u7acb\u65b9\u4f53 gro\u00df"])
    assert rc == 0, capsys.readouterr().err


ISSUE_NAME = "gesture:ri\u202eght\u009b[2J"


def test_live_escapes_what_its_log_writes_to_the_terminal(capsys):
    from vplnet.cli.live import _safe_log

    _safe_log(f"teach: frame 3 labelled {ISSUE_NAME} -> images/000003.png")
    err = capsys.readouterr().err
    assert err == ("vplnet live: teach: frame 3 labelled gesture:ri\\u202eght\\x9b[2J "
                   "-> images/000003.png\n"), err
    _safe_log("centring: move the hand left\a")  # --beep's cue keeps its bell
    assert capsys.readouterr().err == "vplnet live: centring: move the hand left\a\n"
    _safe_log(f"object {ISSUE_NAME}\a\a: grasping")
    assert capsys.readouterr().err == ("vplnet live: object gesture:ri\\u202eght\\x9b[2J"
                                       "\\x07\\x07: grasping\n")


def test_collect_escapes_what_its_log_writes_to_the_terminal(capsys):
    from vplnet.cli.collect import _log

    _log(f"{ISSUE_NAME} not recorded: release gesture:left first\n(forged line)")
    err = capsys.readouterr().err
    assert err == ("vplnet collect: gesture:ri\\u202eght\\x9b[2J not recorded: release "
                   "gesture:left first\\n(forged line)\n"), err
