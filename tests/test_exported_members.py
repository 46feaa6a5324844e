"""The public API is what ``__all__`` says, sorted and complete."""

import types

import pytest

import vplnet
import vplnet.data
import vplnet.evaluation
import vplnet.features
import vplnet.io
import vplnet.nets


@pytest.mark.parametrize("module", [vplnet, vplnet.nets, vplnet.features, vplnet.data,
                                    vplnet.evaluation, vplnet.io],
                         ids=lambda m: m.__name__)
def test_all_is_sorted_and_complete(module):
    assert module.__all__ == sorted(module.__all__)
    public = {n for n, v in vars(module).items()
              if not n.startswith("_") and not isinstance(v, types.ModuleType)}
    if module is vplnet:
        public.add("__version__")
    assert set(module.__all__) == public, set(module.__all__) ^ public
    for name in module.__all__:
        assert getattr(module, name) is not None


def test_version():
    assert vplnet.__version__.count(".") == 2
