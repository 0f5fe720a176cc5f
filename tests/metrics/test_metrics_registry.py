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
    assert set(names()) == {"cubic_root", "anisoshading", "ms_ssim", "fovvideovdp", "lpips", "learned"}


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


def test_registry_capabilities_match_the_metric_classes():
    # cpu_only is read instead of a list of names: it must say what the factory's signature says.
    import importlib
    import inspect

    from translucency.metrics.base import debiasable_names, entry
    from translucency.metrics.matrix import metric_options

    for name in names():
        module_name, attr = entry(name).factory.split(":")
        factory = getattr(importlib.import_module(module_name), attr)
        takes_device = "device" in inspect.signature(factory).parameters
        assert takes_device == (not entry(name).cpu_only), name
        assert ("device" in metric_options(name, device="cpu")) == takes_device
    assert debiasable_names() == ["cubic_root"]
    assert entry("nope") is None


def test_registered_metric_capabilities_are_read():
    from translucency.metrics import base
    from translucency.metrics.matrix import metric_options

    base.register("plain", lambda device="cpu": get("cubic_root"), debiasable=True)
    base.register("numpy_only", lambda: get("cubic_root"), cpu_only=True)
    try:
        assert base.debiasable_names() == ["cubic_root", "plain"]
        assert metric_options("plain", device="cuda") == {"device": "cuda"}
        assert metric_options("numpy_only", device="cuda") == {}
        assert get("numpy_only").name == "cubic_root"
    finally:
        base.unregister("plain")
        base.unregister("numpy_only")
    assert "plain" not in base.names() and base.debiasable_names() == ["cubic_root"]
    with pytest.raises(MetricError, match="'cubic_root' is built in"):
        base.unregister("cubic_root")
    with pytest.raises(MetricError, match="no metric 'plain' is registered"):
        base.unregister("plain")
