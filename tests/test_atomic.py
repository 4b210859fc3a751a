"""The two path questions of ``hands_data.atomic``: where a writer may write (``inside_folder``,
lexical, no link followed) and where a path really is (``is_inside``, every link followed)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from hands_data.atomic import inside_folder, is_inside
from hands_data.errors import OutputLinkError


@pytest.fixture
def tree(tmp_path: Path) -> Path:
    """``root/sub/f``, ``outside/g``, ``root/out -> outside``, ``root/f-link -> outside/g``, and
    ``elsewhere -> root/sub`` (a link from outside into root)."""
    root = tmp_path / "root"
    (root / "sub").mkdir(parents=True)
    (root / "sub" / "f").write_text("f")
    (tmp_path / "outside").mkdir()
    (tmp_path / "outside" / "g").write_text("g")
    (root / "out").symlink_to(tmp_path / "outside", target_is_directory=True)
    (root / "f-link").symlink_to(tmp_path / "outside" / "g")
    (tmp_path / "elsewhere").symlink_to(root / "sub", target_is_directory=True)
    return root


def test_a_folder_is_inside_itself(tree: Path) -> None:
    assert is_inside(tree, tree)
    assert is_inside(str(tree) + "/", tree)
    assert is_inside(tree / "sub" / "..", tree)


def test_below_is_inside_and_beside_is_not(tree: Path) -> None:
    assert is_inside(tree / "sub" / "f", tree)
    assert is_inside(tree / "sub" / "not-yet", tree)  # a missing part is taken as spelled
    assert not is_inside(tree.parent / "outside", tree)
    assert not is_inside(tree.parent, tree)
    assert not is_inside(tree.parent / "rootx", tree)  # a common prefix of the name is not a folder


def test_links_are_followed(tree: Path) -> None:
    assert not is_inside(tree / "out" / "g", tree)  # a link inside that leads out
    assert not is_inside(tree / "f-link", tree)
    assert is_inside(tree.parent / "elsewhere" / "f", tree)  # a link from elsewhere into it
    assert is_inside(tree / "sub", tree.parent / "elsewhere")  # the folder given through a link


def test_dot_dot_is_taken_after_the_link_before_it(tree: Path) -> None:
    # lexically root/out/.. is root; really it is outside/.. (the parent of root)
    assert not is_inside(tree / "out" / ".." / "root" / "sub" / ".." / ".." / "outside", tree)
    assert is_inside(tree / "out" / ".." / "root" / "sub", tree)
    assert not is_inside(tree / ".." / "outside", tree)


def test_relative_paths_are_from_the_working_folder(tree: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tree)
    assert is_inside("sub/f", tree)
    assert is_inside(".", tree)
    assert not is_inside("..", tree)


def test_a_loop_of_links_raises_nothing(tree: Path) -> None:
    (tree / "a").symlink_to(tree / "b")
    (tree / "b").symlink_to(tree / "a")
    assert isinstance(is_inside(tree / "a", tree), bool)


def test_inside_folder_joins_without_resolving(tree: Path) -> None:
    assert inside_folder(tree, "sub/f") == tree / "sub" / "f"
    assert inside_folder(tree, "new/dir/file") == tree / "new" / "dir" / "file"  # missing: made later
    # the file itself may be a link (a write replaces it, a delete removes it)
    assert inside_folder(tree, "f-link") == tree / "f-link"
    # the root may be a link (the user chose it)
    assert inside_folder(tree.parent / "elsewhere", "f") == tree.parent / "elsewhere" / "f"


def test_inside_folder_refuses_a_linked_folder(tree: Path) -> None:
    with pytest.raises(OutputLinkError) as info:
        inside_folder(tree, "out/g")
    assert info.value.path == tree / "out"
    assert os.readlink(tree / "out") == str(tree.parent / "outside")


@pytest.mark.parametrize("rel", ["", ".", "..", "../x", "sub/../f", "sub//f", "/etc/passwd", "sub/", "a\0b"])
def test_inside_folder_refuses_a_path_that_is_not_plainly_below(tree: Path, rel: str) -> None:
    with pytest.raises(ValueError, match="relative path below the folder"):
        inside_folder(tree, rel)
