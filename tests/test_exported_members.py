"""The public API is what ``__all__`` says, sorted and complete."""

import vplnet
import vplnet.nets


def test_all_is_sorted_and_complete():
    for module in (vplnet, vplnet.nets):
        assert module.__all__ == sorted(module.__all__)
        public = {n for n in dir(module) if not n.startswith("_") and n not in {"nets", "data",
                                                                               "evaluation", "cli"}}
        public |= {"__version__"} if module is vplnet else set()
        assert set(module.__all__) == public, set(module.__all__) ^ public
        for name in module.__all__:
            assert getattr(module, name) is not None


def test_version():
    assert vplnet.__version__.count(".") == 2
