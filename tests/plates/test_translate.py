import pytest

from plates.translate import UntranslatableError, translate


@pytest.mark.parametrize(
    ("table", "text", "braille"),
    [
        ("zhcn-cbs", "你好世界", "⠝⠓⠖⠄⠱⠛⠑"),
        ("zhcn-g1", "你好世界", "⠝⠊⠄⠓⠖⠄⠱⠆⠛⠑⠆"),
        ("zh-chn", "你好世界", "⠝⠊⠓⠖⠱⠆⠛⠑"),
        ("en-ueb-g2", "hello world", "⠓⠑⠇⠇⠕⠀⠸⠺"),
        ("en-ueb-g1", "hello world", "⠓⠑⠇⠇⠕⠀⠺⠕⠗⠇⠙"),
        ("en-ueb-g1", "Exit 42", "⠠⠑⠭⠊⠞⠀⠼⠙⠃"),
    ],
)
def test_known_translations(table, text, braille):
    tr = translate(text, table)
    assert tr.braille == braille
    assert tr.masks == tuple(ord(c) - 0x2800 for c in braille)


def test_masks_use_bit_n_minus_1_for_dot_n():
    # "h" is dots 1-2-5 → bits 0, 1, 4
    assert translate("h", "en-ueb-g1").masks == (0b10011,)


def test_source_map_covers_contractions_and_multicell_signs():
    tr = translate("hello world", "en-ueb-g2")
    # ⠸⠺ = "world": both cells come from characters 6..11
    assert tr.src[-2:] == ((6, 11), (6, 11))
    assert tr.src[:5] == tuple((i, i + 1) for i in range(5))
    zh = translate("你好世界", "zhcn-cbs")
    # 好 (index 1) becomes three cells ⠓⠖⠄
    assert [s for s in zh.src] == [(0, 1), (1, 2), (1, 2), (1, 2), (2, 3), (3, 4), (3, 4)]


@pytest.mark.parametrize(
    ("table", "text", "bad_index"),
    [
        ("en-ueb-g2", "hot ☃ drinks", 4),  # liblouis would print a '\x2603' escape with a dot-7 cell
        ("zhcn-cbs", "你好☃世界", 2),
        ("zhcn-g1", "你好☃", 2),  # zhcn-g1 silently prints a blank cell instead
        ("en-ueb-g2", "tab\there", 3),
        ("en-ueb-g2", "你好", 0),
    ],
)
def test_untranslatable_characters_are_reported_with_positions_and_table(table, text, bad_index):
    with pytest.raises(UntranslatableError) as err:
        translate(text, table)
    assert err.value.table == table
    assert bad_index in [i for i, _ in err.value.positions]
    assert table in str(err.value) and f"at {bad_index}" in str(err.value)


def test_every_unsupported_character_is_listed():
    with pytest.raises(UntranslatableError) as err:
        translate("a☃b☃", "en-ueb-g1")
    assert err.value.positions == [(1, "☃"), (3, "☃")]


@pytest.mark.parametrize("text", ["", "   "])
def test_empty_text_is_an_error(text):
    with pytest.raises(ValueError, match="empty line"):
        translate(text, "en-ueb-g2")


def test_unknown_table_names_the_allowed_ones():
    with pytest.raises(ValueError, match="allowed: .*en-ueb-g2"):
        translate("hi", "en-us-g2")
