"""The registry without torch: the NumPy metrics work, the torch ones say how to install it."""
import subprocess
import sys
import textwrap

import pytest

from translucency.errors import MetricError
from translucency.metrics import get, names


def test_every_registered_metric_has_the_interface():
    for name in ("cubic_root", "anisoshading"):
        metric = get(name)
        assert metric.name == name and callable(metric.distance) and callable(metric.pairwise)
    assert set(names()) == {"cubic_root", "anisoshading", "ms_ssim", "fovvideovdp", "lpips"}


@pytest.mark.parametrize("name", ["ms_ssim", "fovvideovdp", "lpips"])
def test_missing_torch_is_one_clear_error(monkeypatch, name):
    monkeypatch.setitem(sys.modules, "torch", None)  # makes 'import torch' raise ImportError
    with pytest.raises(MetricError, match=r"needs the package 'torch'.*pip install 'translucency\[perceptual\]'"):
        get(name)


def test_package_imports_and_numpy_metrics_run_without_torch():
    code = textwrap.dedent(
        """
        import sys
        class Block:
            def find_spec(self, name, path=None, target=None):
                if name.split('.')[0] in ('torch', 'torchvision', 'lpips', 'pytorch_msssim', 'pyfvvdp'):
                    raise ImportError('blocked ' + name)
        sys.meta_path.insert(0, Block())
        import numpy as np
        import translucency.metrics as m
        from translucency.cli import build_parser
        build_parser()
        x = np.random.default_rng(0).random((3, 16, 16, 3))
        print(m.get('cubic_root').pairwise(x).shape, 'torch' in sys.modules)
        from translucency.errors import MetricError
        try:
            m.get('lpips')
        except MetricError as exc:
            print(exc)
        """
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.splitlines()[0] == "(3, 3) False"
    assert "pip install 'translucency[perceptual]'" in out.stdout
