"""benchmarks/step_anatomy.py's step variants (lanes: warp shuffles, CUDA only; pairs; tiled) checked without a GPU."""
from __future__ import annotations

import sys
from pathlib import Path

import pytest

wp = pytest.importorskip("warp")
sys.path.insert(0, str(Path(__file__).parents[1] / "benchmarks"))


def test_step_anatomy_refuses_lanes_on_the_cpu():
    """No warps on Warp's CPU device: asking for lanes there fails before any work."""
    import step_anatomy

    with pytest.raises(ValueError, match="CUDA"):
        step_anatomy.anatomy(None, None, 3, caps=(), threads=(128,), device="cpu", lanes=(2,))
    with pytest.raises(SystemExit):
        step_anatomy.main(["--device", "cpu", "--lanes", "2"])


def test_step_anatomy_lanes_kernels_compile_for_sm90(tmp_path):
    """Compiled by NVRTC for sm_90 (no GPU needed): the forces are summed with warp shuffles and the kernel keeps
    the product's 128 registers a thread or fewer (16 warps an SM)."""
    import kernel_resources as kr
    import step_anatomy

    wp.init()
    if 90 not in wp.get_cuda_supported_archs():
        pytest.skip("this Warp build cannot compile for sm_90")
    for lanes in (2, 4):
        module = step_anatomy.lanes_kernel(lanes).module
        ptx = wp.compile_aot_module(module, arch=90, module_dir=tmp_path / f"ptx{lanes}", use_ptx=True)
        assert "shfl.sync.bfly.b32" in ptx[0].read_text()
        cubins = wp.compile_aot_module(module, arch=90, module_dir=tmp_path / f"cubin{lanes}", use_ptx=False)
        regs = [r["registers"] for c in cubins for r in kr.cubin_resources(Path(c)).values()]
        assert regs and max(regs) <= 128


@pytest.mark.parametrize("damping", [None, (50.0, 1e-8)])
def test_step_anatomy_one_lane_kernel_is_the_step(damping):
    """``lanes_kernel(1)`` (no shuffle, so it runs on Warp's CPU device) with the launch padded to whole thread
    blocks gives the product's state after one step to rounding, with and without stiffness damping (beta v)."""
    import numpy as np
    import step_anatomy

    from flexwheel.kernels import make_integrator
    from flexwheel.kernels import verify as V
    from flexwheel.kernels.warp_backend import step_kernel

    model = V.verification_model(0.08, 1)
    it = make_integrator(model, V.omega_of(model, 300.0), 3, backend="warp", damping=damping)
    rng = np.random.default_rng(2)
    it.set_state(rng.standard_normal((4, 2, model.n)) * 1e-6, rng.standard_normal((4, 2, model.n)) * 1e-3)
    b = it._b
    src, dst = b.bufs[b.cur], b.bufs[1 - b.cur]
    dim = b.tab.n_nodes * b.tab.nh
    out = []
    for kernel, n, extra in ((step_kernel, dim, []), (step_anatomy.lanes_kernel(1), -(-dim // 128) * 128, [dim])):
        inputs = b._step_inputs(0, src, dst)
        for x in dst:
            x.zero_()
        wp.launch(kernel, dim=n, inputs=inputs[:2] + extra + inputs[2:], device=b.device)
        out.append(np.concatenate([x.numpy() for x in dst]))
    assert dim % 128 and np.abs(out[0]).max() > 0
    assert np.abs(out[1] - out[0]).max() <= 1e-14 * np.abs(out[0]).max()


@pytest.mark.parametrize("H, damping", [(3, None), (4, (50.0, 1e-8)), (4, None)])
def test_step_anatomy_pairs_and_ahead_kernels_are_the_step(H, damping):
    """``pairs_kernel`` (two harmonics a thread) and ``ahead_force`` (columns loaded a round ahead, the last round
    masked) give the product's state after one step to rounding for an even (H = 3) and an odd (H = 4: the last
    thread of a node updates one harmonic) number of harmonics, every block width, with and without stiffness
    damping; every value is written (none left at the buffer's NaN)."""
    import numpy as np
    import step_anatomy

    from flexwheel.kernels import make_integrator
    from flexwheel.kernels import verify as V
    from flexwheel.kernels.warp_backend import step_kernel

    model = V.verification_model(0.08, 1)
    it = make_integrator(model, V.omega_of(model, 300.0), H, backend="warp", damping=damping)
    rng = np.random.default_rng(3)
    it.set_state(rng.standard_normal((H + 1, 2, model.n)) * 1e-6, rng.standard_normal((H + 1, 2, model.n)) * 1e-3)
    b = it._b
    src, dst = b.bufs[b.cur], b.bufs[1 - b.cur]
    N, nh = b.tab.n_nodes, b.tab.nh
    out = []
    kernels = [(step_kernel, N * nh)] + [(step_anatomy.pairs_kernel(w), N * ((nh + 1) // 2)) for w in (1, 2, 4)]
    kernels += [(step_anatomy.with_force(step_anatomy.ahead_force(w), pre), N * nh)
                for w, pre in step_anatomy.AHEAD.values()]
    for kernel, n in kernels:
        for x in dst:
            x.fill_(np.nan)
        wp.launch(kernel, dim=n, inputs=b._step_inputs(0, src, dst), device=b.device)
        out.append(np.concatenate([x.numpy() for x in dst]))
    assert np.isfinite(out[0]).all() and np.abs(out[0]).max() > 0
    for o in out[1:]:
        assert np.isfinite(o).all() and np.abs(o - out[0]).max() <= 1e-14 * np.abs(out[0]).max()


@pytest.mark.parametrize("C", [4, 16])
def test_step_anatomy_sliced_blocks_hold_every_block_and_give_the_step(C):
    """``sliced_blocks`` (SELL-C) keeps every node block, each at its slice's row b and its node's lane, and the
    step on them (``with_force(sliced_force(C))``) gives the product's state after one step to rounding."""
    import numpy as np
    import step_anatomy

    from flexwheel.kernels import make_integrator
    from flexwheel.kernels import verify as V
    from flexwheel.kernels.warp_backend import step_kernel

    model = V.verification_model(0.08, 1)
    it = make_integrator(model, V.omega_of(model, 300.0), 3, backend="warp")
    b = it._b
    nt = b.nodes
    nptr, scol, sval = step_anatomy.sliced_blocks(nt.bptr, nt.bcol, nt.bval, C)
    for i in range(len(nt.bptr) - 1):
        r0, n = nptr[2 * i], nptr[2 * i + 1]
        assert n == nt.bptr[i + 1] - nt.bptr[i]
        for j, e in enumerate(range(nt.bptr[i], nt.bptr[i + 1])):
            assert scol[C * (r0 + j) + i % C] == nt.bcol[e]
            assert np.array_equal(sval[C * (12 * (r0 + j) + np.arange(12)) + i % C], nt.bval[e])
    rng = np.random.default_rng(4)
    it.set_state(rng.standard_normal((4, 2, model.n)) * 1e-6, rng.standard_normal((4, 2, model.n)) * 1e-3)
    src, dst = b.bufs[b.cur], b.bufs[1 - b.cur]
    tables = [wp.array(nptr, dtype=wp.int32), wp.array(scol, dtype=wp.int32), wp.array(sval, dtype=wp.float64)]
    out = []
    for kernel, arrays in ((step_kernel, None), (step_anatomy.with_force(step_anatomy.sliced_force(C)), tables)):
        inputs = b._step_inputs(0, src, dst)
        if arrays:
            inputs[2:5] = arrays
        for x in dst:
            x.fill_(np.nan)
        wp.launch(kernel, dim=b.tab.n_nodes * b.tab.nh, inputs=inputs, device=b.device)
        out.append(np.concatenate([x.numpy() for x in dst]))
    assert np.isfinite(out[1]).all() and np.abs(out[0]).max() > 0
    assert np.abs(out[1] - out[0]).max() <= 1e-14 * np.abs(out[0]).max()


def test_use_order_sets_the_node_tables_curve_and_window(monkeypatch):
    """step_anatomy.use_order: "hilbert8" / "rcm64" set the node tables' curve and window (a permutation, windows
    sorted by block count), a bad name is refused."""
    import numpy as np
    import step_anatomy

    from flexwheel.kernels import make_integrator, operators
    from flexwheel.kernels import verify as V

    monkeypatch.setattr(operators, "NODE_CURVE", operators.NODE_CURVE)
    monkeypatch.setattr(operators, "NODE_WINDOW", operators.NODE_WINDOW)
    model = V.verification_model(0.08, 2)
    for name, curve, w in (("hilbert8", "hilbert", 8), ("rcm64", "rcm", 64), ("hilbert", "hilbert", 1)):
        step_anatomy.use_order(name)
        assert (operators.NODE_CURVE, operators.NODE_WINDOW) == (curve, w)
        it = make_integrator(model, 100.0, 1, backend="warp")
        nodes = it._b.nodes
        assert np.array_equal(nodes.order, operators.node_order(it._tab, w, curve))
        blocks = np.diff(nodes.bptr)
        assert all(np.all(np.diff(x) <= 0) for x in np.split(blocks, np.arange(w, len(blocks), w)))
    with pytest.raises(ValueError, match="order"):
        step_anatomy.use_order("morton")


def test_tiles_map_every_block_to_its_patch_halo():
    """warp_tiled.tiles: each block's local column points at its own column in its patch's halo, the halo holds
    exactly the columns the patch reads, thread blocks are whole warps; a halo too big for the tile is refused, and
    with ``blocks`` a halo that fits but not with the patch's block values."""
    import numpy as np
    import warp_tiled

    from flexwheel.kernels import make_integrator
    from flexwheel.kernels import verify as V

    model = V.verification_model(0.08, 2)
    nt = make_integrator(model, 100.0, 3, backend="warp")._b.nodes
    tl = warp_tiled.tiles(nt.bptr, nt.bcol, 4, 5, 3)
    N = len(nt.bptr) - 1
    assert (tl.threads, tl.n_chunks, tl.n_patches, tl.blocks) == (32, 2, -(-N // 5), False)
    for p in range(tl.n_patches):
        s, e = nt.bptr[5 * p], nt.bptr[min(N, 5 * p + 5)]
        halo = tl.halo[tl.hptr[p]:tl.hptr[p + 1]]
        assert np.array_equal(halo, np.unique(nt.bcol[s:e]))
        assert np.array_equal(halo[tl.local[s:e]], nt.bcol[s:e])
    with pytest.raises(ValueError, match="shared tile"):
        warp_tiled.tiles(nt.bptr, nt.bcol, 33, N, 33)
    assert 6 * N <= warp_tiled.CAP < 6 * N + 12 * len(nt.bcol)
    assert warp_tiled.tiles(nt.bptr, nt.bcol, 33, 5, 3, blocks=True).blocks
    warp_tiled.tiles(nt.bptr, nt.bcol, 33, N, 1)
    with pytest.raises(ValueError, match=f"{len(nt.bcol)} node blocks' values.*no block staging"):
        warp_tiled.tiles(nt.bptr, nt.bcol, 33, N, 1, blocks=True)


def tiled_steps(monkeypatch, damping, variants, module=None):
    """States after one step from the same random state on a quadratic mesh in Hilbert order (the product's order
    restored after the test): the product's, then ``module``'s (default warp_tiled) tiled step for each (P, kc,
    blocks) of variants; and the node tables."""
    import numpy as np
    import step_anatomy
    import warp_tiled

    from flexwheel.kernels import make_integrator, operators
    from flexwheel.kernels import verify as V
    from flexwheel.kernels.warp_backend import step_kernel

    module = module or warp_tiled
    monkeypatch.setattr(operators, "NODE_CURVE", operators.NODE_CURVE)
    monkeypatch.setattr(operators, "NODE_WINDOW", operators.NODE_WINDOW)
    model = V.verification_model(0.08, 2)
    step_anatomy.use_order("hilbert")
    it = make_integrator(model, V.omega_of(model, 300.0), 3, backend="warp", damping=damping)
    rng = np.random.default_rng(3)
    it.set_state(rng.standard_normal((4, 2, model.n)) * 1e-6, rng.standard_normal((4, 2, model.n)) * 1e-3)
    b = it._b
    src, dst = b.bufs[b.cur], b.bufs[1 - b.cur]
    out = []
    for P, kc, blocks in [(0, 0, False)] + variants:
        for x in dst:
            x.zero_()
        if P == 0:
            wp.launch(step_kernel, dim=b.tab.n_nodes * b.tab.nh, inputs=b._step_inputs(0, src, dst), device=b.device)
        else:
            tl = module.tiles(b.nodes.bptr, b.nodes.bcol, b.tab.nh, P, kc, blocks)
            arrs = [wp.array(x, dtype=wp.int32, device=b.device) for x in (tl.hptr, tl.halo, tl.local)]
            wp.launch(module.tiled_kernel, dim=tl.n_patches * tl.n_chunks * tl.threads, device=b.device,
                      inputs=[b.tab.n_nodes, P, tl.kc, tl.threads, tl.n_chunks, int(tl.blocks), *arrs,
                              *b._step_inputs(0, src, dst)])
        out.append(np.stack([x.numpy() for x in dst]))
    return out, b.nodes


@pytest.mark.parametrize("damping", [None, (50.0, 1e-8)])
def test_tiled_step_is_the_step_on_the_cpu(monkeypatch, damping):
    """The shared-memory step (each CPU thread stages its patch's whole halo, as the GPU's threads do together)
    gives the product's state after one step bit for bit, with two chunk widths (harmonics split 2 + 2 and
    3 + 1), its patch's block values staged in the tile too or not, on a quadratic mesh in Hilbert order, with and
    without stiffness damping."""
    import numpy as np

    out, _ = tiled_steps(monkeypatch, damping, [(5, 2, False), (3, 3, False), (5, 2, True), (3, 3, True)])
    assert np.abs(out[0]).max() > 0
    assert all(np.array_equal(x, out[0]) for x in out[1:])


def test_tiled_step_reads_the_staged_block_values(monkeypatch, tmp_path):
    """A copy of warp_tiled whose threads read the staged block values one place off in the tile: its staged step
    differs from the product's in every patch (each patch's blocks come from the tile, not global memory), its
    unstaged step (stage_blocks = 0) is still the product's bit for bit."""
    import importlib

    import numpy as np
    import warp_tiled

    src = Path(warp_tiled.__file__).read_text()
    assert src.count("bo = size - v0\n") == 1
    (tmp_path / "warp_tiled_off.py").write_text(src.replace("bo = size - v0\n", "bo = size - v0 + 1\n"))
    monkeypatch.syspath_prepend(str(tmp_path))
    off = importlib.import_module("warp_tiled_off")
    P = 5
    (ref, unstaged, staged), nodes = tiled_steps(monkeypatch, None, [(P, 2, False), (P, 2, True)], off)
    assert np.array_equal(unstaged, ref)
    moved = np.abs(staged - ref).reshape(2, len(nodes.bptr) - 1, -1).max(axis=(0, 2)) > 0  # a node's state
    assert all(moved[a:a + P].any() for a in range(0, len(moved), P))


def test_tiled_kernel_compiles_for_sm90_with_its_shared_tile(tmp_path):
    """NVRTC, sm_90: the kernel declares the CAP-double shared tile and its two barriers, within 128 registers."""
    import kernel_resources as kr
    import warp_tiled

    wp.init()
    if 90 not in wp.get_cuda_supported_archs():
        pytest.skip("this Warp build cannot compile for sm_90")
    ptx = wp.compile_aot_module(warp_tiled, arch=90, module_dir=tmp_path / "ptx", use_ptx=True)[0].read_text()
    assert f"tile[{8 * warp_tiled.CAP}]" in ptx and ptx.count("bar.sync") == 2
    cubins = wp.compile_aot_module(warp_tiled, arch=90, module_dir=tmp_path / "cubin", use_ptx=False)
    regs = [r["registers"] for c in cubins for r in kr.cubin_resources(Path(c)).values()]
    assert regs and max(regs) <= 128


def test_load_chains_count_the_rounds_of_the_force_loops():
    """kernel_resources.chains against the force loops' rounds walked one by one (product: fours, then ones, two
    dependent loads each; ahead_force: the first columns, then one load a round of width blocks)."""
    import numpy as np
    import kernel_resources as kr

    def walk(n, width, ahead):
        b, loads = 0, 1 if ahead else 0
        if ahead:
            while b < n:
                loads, b = loads + 1, b + width
            return loads
        while b + 3 < n:
            loads, b = loads + 2, b + 4
        while b < n:
            loads, b = loads + 2, b + 1
        return loads

    nb = np.arange(1, 30)
    c = kr.chains(nb)
    assert list(c["product"]) == [walk(n, 4, False) for n in nb]
    assert list(c["a4"]) == [walk(n, 4, True) for n in nb]
    assert list(c["a2"]) == [walk(n, 2, True) for n in nb]
