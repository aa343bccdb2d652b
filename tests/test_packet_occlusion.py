"""intersect_occlude_packet (kernels/packet.cl), which render_pass uses to find the closest hits
of the paths' rays and the occlusion of the previous vertices' shadow rays in one pass over the
shapes: its closest hits equal intersect_packet's bit for bit, and its occlusion equals brute
force, with lanes of either packet left out (tmax < 0) as for dead paths."""

from __future__ import annotations

import numpy as np
import pytest
from test_bvh import brute_force, primitive_centres, random_rays
from test_packet import packet_trace, random_shapes, shape_harness


def trace_occlude(h, origins, dirs, tmax, shadow_origins, shadow_dirs, shadow_tmax):
    n = len(origins)
    t, tb = h.output(n)
    prim, pb = h.output(n, np.int32)
    occluded, ob = h.output(n, np.int32)
    f32 = np.float32
    h.run(
        "trace_occlude_packet",
        -(-n // 8),
        *h.scene_args,
        *(h.buffer(a.astype(f32)) for a in (origins, dirs, tmax)),
        *(h.buffer(a.astype(f32)) for a in (shadow_origins, shadow_dirs, shadow_tmax)),
        np.int32(n),
        tb,
        pb,
        ob,
    )
    return h.read(t, tb), h.read(prim, pb), h.read(occluded, ob).astype(bool)


@pytest.mark.parametrize(("seed", "count"), [(11, 2), (12, 9), (13, 32)])
def test_closest_hits_and_occlusion_in_one_pass(seed, count):
    rng = np.random.default_rng(seed)
    h = shape_harness(random_shapes(rng, count))
    n = 1001  # the last item has one live lane
    origins, dirs = random_rays(rng, n, 10.0, targets=primitive_centres(h))
    shadow_origins, shadow_dirs = random_rays(rng, n, 10.0, targets=primitive_centres(h))
    # shadow rays that end before, after or near their first hit; some lanes without a ray
    t_all, margin = brute_force(h, shadow_origins, shadow_dirs)
    t_first = t_all.min(axis=1)
    reach = np.where(np.isfinite(t_first), t_first, 10.0)
    shadow_tmax = reach * rng.uniform(0.3, 1.7, n)
    shadow_tmax[rng.random(n) < 0.2] = -1.0
    tmax = np.where(rng.random(n) < 0.2, -1.0, np.inf)

    t, prim, occluded = trace_occlude(
        h, origins, dirs, tmax, shadow_origins, shadow_dirs, shadow_tmax
    )

    live = tmax > 0
    t_ref, prim_ref, _ = packet_trace(h, origins[live], dirs[live])
    np.testing.assert_array_equal(t[live], t_ref)
    np.testing.assert_array_equal(prim[live], prim_ref)
    assert np.all(prim[~live] == -1) and np.all(np.isinf(t[~live]))

    wanted = shadow_tmax > 0
    assert not occluded[~wanted].any(), "a lane without a shadow ray reads as occluded"
    expected = np.any(t_all < shadow_tmax[:, None], axis=1)
    # rays that graze an edge or end within float error of a surface may go either way
    clear = np.all(np.abs(margin) > 1e-4, axis=1)
    clear &= np.all(np.abs(t_all - shadow_tmax[:, None]) > 1e-4 * (reach[:, None] + 10.0), axis=1)
    check = wanted & clear
    assert check.mean() > 0.6 and 0.2 < expected[check].mean() < 0.8, "badly chosen rays"
    wrong = check & (occluded != expected)
    assert not wrong.any(), f"{int(wrong.sum())} shadow rays disagree with brute force"
