/* BVH traversal of a BVH_WIDTH-wide tree whose nodes hold all children's boxes, component-
 * major (pyrt/bvh.py builds it, pyrt/layout.py declares it). One step tests the ray against
 * every child box at once with vector operations (the SIMD lanes of a CPU serve one ray, as
 * PoCL cannot vectorize the branchy traversal across work items), tests the primitives of the
 * leaf children it hits, and continues with the nearest interior child that was hit; the
 * others go on the stack farthest first, with their entry distances, so that they are skipped
 * on the way back when a closer hit was found meanwhile. Any-hit (shadow rays) returns at the
 * first hit. BVH_STACK_SIZE (pyrt/flatten.py) is at least the tree's worst case. */

#ifndef BVH_STACK_SIZE
#define BVH_STACK_SIZE 64
#endif

/* lane_mask: bit i set where lane i of a comparison result is true. On x86 (PoCL compiles for
 * the host) the sign-bit mask instruction; LLVM makes 7 instructions of the portable form
 * (1.02-1.04x on incoherent rays, 1.05x on the 1M-triangle render, in one process).
 * lane_mask8 is the 8-lane one whatever the tree's width (kernels/bundle.cl's lanes). */
#if defined(__AVX__)
#define lane_mask8(m) __builtin_ia32_movmskps256(as_float8(m))
#else
#define lane_mask8(m)                                                                           \
    (((m).s0 & 1) | ((m).s1 & 2) | ((m).s2 & 4) | ((m).s3 & 8) | ((m).s4 & 16) | ((m).s5 & 32) | \
     ((m).s6 & 64) | ((m).s7 & 128))
#endif
#if BVH_WIDTH == 4
typedef float4 floatw;
typedef int4 intw;
#define vloadw vload4
#define vstorew vstore4
#if defined(__SSE__)
#define lane_mask(m) __builtin_ia32_movmskps(as_float4(m))
#else
#define lane_mask(m) (((m).s0 & 1) | ((m).s1 & 2) | ((m).s2 & 4) | ((m).s3 & 8))
#endif
#elif BVH_WIDTH == 8
typedef float8 floatw;
typedef int8 intw;
#define vloadw vload8
#define vstorew vstore8
#define lane_mask(m) lane_mask8(m)
#endif

/* Per ray: for each axis, which of a slab's planes is entered first (by the sign of 1/d, so
 * that -0 counts as negative), and the origin and 1/d broadcast to every lane. */
typedef struct BoxRay {
    floatw ox, oy, oz;
    floatw ix, iy, iz;
    int near_x, near_y, near_z; /* 0: lo is the near plane, 1: hi is */
} BoxRay;

inline BoxRay box_ray_setup(Ray ray) {
    BoxRay b;
    float3 inv_dir = 1.0f / ray.dir; /* +-inf for a zero component: what the slab test wants */
    b.ox = (floatw)(ray.origin.x);
    b.oy = (floatw)(ray.origin.y);
    b.oz = (floatw)(ray.origin.z);
    b.ix = (floatw)(inv_dir.x);
    b.iy = (floatw)(inv_dir.y);
    b.iz = (floatw)(inv_dir.z);
    b.near_x = signbit(inv_dir.x) ? 1 : 0;
    b.near_y = signbit(inv_dir.y) ? 1 : 0;
    b.near_z = signbit(inv_dir.z) ? 1 : 0;
    return b;
}

/* a > b ? a : b, which is the x86 max instruction; with a NaN in a it keeps b. */
inline floatw max_keep(floatw a, floatw b) { return select(b, a, a > b); }
inline floatw min_keep(floatw a, floatw b) { return select(b, a, a < b); }

/* Entry distances of the ray into every child box of a node, and which boxes it enters within
 * (0, tmax): a vector mask (box_inside) or bits (box_entries). A ray in a slab's boundary
 * plane with a zero direction component gives 0 * inf = NaN for that plane; it stays in that
 * (closed) slab for every t, so the plane must not constrain it: max_keep and min_keep drop
 * NaN distances. */
__attribute__((always_inline)) inline intw box_inside(__global const BVHNode* n, const BoxRay* b,
                                                      float tmax, floatw* entry) {
    __global const float* planes[2] = {&n->lo[0][0], &n->hi[0][0]};
    floatw nx = (vloadw(0, planes[b->near_x]) - b->ox) * b->ix;
    floatw ny = (vloadw(1, planes[b->near_y]) - b->oy) * b->iy;
    floatw nz = (vloadw(2, planes[b->near_z]) - b->oz) * b->iz;
    floatw fx = (vloadw(0, planes[1 - b->near_x]) - b->ox) * b->ix;
    floatw fy = (vloadw(1, planes[1 - b->near_y]) - b->oy) * b->iy;
    floatw fz = (vloadw(2, planes[1 - b->near_z]) - b->oz) * b->iz;
    floatw enter = max_keep(nz, max_keep(ny, max_keep(nx, (floatw)(0.0f))));
    floatw leave = min_keep(fz, min_keep(fy, min_keep(fx, (floatw)(tmax))));
    /* 1 + 2 gamma(3) keeps the slab test conservative under rounding (pbrt's bound) */
    *entry = enter;
    return enter <= leave * 1.0000004f;
}
__attribute__((always_inline)) inline int box_entries(__global const BVHNode* n, const BoxRay* b,
                                                      float tmax, floatw* entry) {
    return lane_mask(box_inside(n, b, tmax, entry));
}

/* The closest hit is the nearest, and among equally near ones the lowest primitive: the hit
 * of a ray does not depend on the order in which nodes are visited (kernels/bundle.cl visits
 * them in another). Tests take hits up to `hit_limit` (tmax, and tmax itself once a hit is
 * found) and keep_hit settles ties. */
inline float hit_limit(float tmax, const Hit* hit) {
    return hit->primitive >= 0 ? nextafter(tmax, INF_F) : tmax;
}
inline bool keep_hit(float t, int prim, float tmax, const Hit* hit) {
    return t < tmax || prim < hit->primitive;
}

/* Test the primitives first..first+count-1 of the leaf order; tmax shrinks to each closer hit. */
inline bool intersect_leaf(const SceneData* scene, int first, int count, Ray ray, RayTri rt,
                           bool any_hit, float* tmax, Hit* hit) {
    bool found = false;
    for (int i = first; i < first + count; ++i) {
        int prim = scene->primitive_index[i];
        float t, u, v;
        bool ok = false;
        float limit = hit_limit(*tmax, hit);
#ifdef HAS_SHAPES
        if (prim < scene->shape_count) {
            ok = intersect_shape(&scene->shapes[prim], ray, 0.0f, limit, &t, &u, &v);
        } else
#endif
        {
#ifdef HAS_TRIANGLES
            ok = intersect_triangle_corners(corner_row(scene, prim - scene->shape_count, 0),
                                            CORNER_BLOCK, rt, 0.0f, limit, &t, &u, &v);
#endif
        }
#ifdef RAY_SKIPS
        if (ok && rt.skip_count > 0 && ray_skips(&rt, prim, t)) {
#ifdef HAS_SHAPES
            /* a passed shape may be hit again further on (a sphere's far side) */
            ok = prim < scene->shape_count &&
                 intersect_shape(&scene->shapes[prim], ray, rt.skip_t, limit, &t, &u, &v);
#else
            ok = false;
#endif
        }
#endif
        if (ok && keep_hit(t, prim, *tmax, hit)) {
            *tmax = t;
            hit->t = t;
            hit->primitive = prim;
            hit->u = u;
            hit->v = v;
            found = true;
            if (any_hit) return true;
        }
    }
    return found;
}

#ifdef HAS_TRIANGLES
#if CORNER_BLOCK != 8
#error "CORNER_BLOCK must be 8"
#endif
/* Lanes j of the rows a and b (the same row of two consecutive blocks) for the 8 triangles that
 * start at lane `offset` of a: a[offset + j] while offset + j < 8, then b[offset + j - 8]. */
inline float8 straddling_row(float8 a, float8 b, int8 turn, int8 from_b) {
#if defined(__AVX2__)
    float8 ta = as_float8(__builtin_ia32_permvarsf256(a, turn));
    float8 tb = as_float8(__builtin_ia32_permvarsf256(b, turn));
#else
    float8 ta = shuffle(a, as_uint8(turn)), tb = shuffle(b, as_uint8(turn));
#endif
    return select(ta, tb, from_b);
}

/* The closest (with any_hit: any) hit of 8 triangles tested at once: t, b1, b2 and unsure as
 * triangle_ray_space8 gives them, lane j triangle index[j] of the triangle array where in_leaf.
 * Returns whether it took a hit. */
inline bool settle_triangles8(const SceneData* scene, float8 t, float8 b1, float8 b2, int8 unsure,
                              int8 index, int8 in_leaf, RayTri rt, float limit, float* tmax,
                              Hit* hit) {
    t = select((float8)(INF_F), t, in_leaf);
#ifdef RAY_SKIPS
    for (int s = 0; s < rt.skip_count; ++s) { /* triangles the ray passes (ray_skips) */
        t = select(t, (float8)(INF_F), (index + scene->shape_count == rt.skip[s]) &
                                           (t <= rt.skip_t));
    }
#endif
    int unsure_bits = lane_mask8(unsure & in_leaf);
    if (unsure_bits) { /* hits that may lie behind the origin: settled exactly */
        float lanes_t[8];
        int lanes_index[8];
        vstore8(t, 0, lanes_t);
        vstore8(index, 0, lanes_index);
        for (; unsure_bits != 0; unsure_bits &= unsure_bits - 1) {
            int k = 31 - clz(unsure_bits & -unsure_bits);
            if (!triangle_ahead(corner_row(scene, lanes_index[k], 0), CORNER_BLOCK, rt)) {
                lanes_t[k] = INF_F;
            }
        }
        t = vload8(0, lanes_t);
    }
    float4 half_min = fmin(t.lo, t.hi);
    float2 quarter_min = fmin(half_min.lo, half_min.hi);
    float best = fmin(quarter_min.x, quarter_min.y);
    if (!(best < limit)) return false;
    /* the first lane at the minimum: the lowest of equally near triangles */
    float lanes_t[8], lanes_b1[8], lanes_b2[8];
    int lanes_index[8];
    vstore8(t, 0, lanes_t);
    int k = 0;
    while (lanes_t[k] != best) ++k;
    vstore8(index, 0, lanes_index);
    int prim = scene->shape_count + lanes_index[k];
    if (!keep_hit(best, prim, *tmax, hit)) return false;
    vstore8(b1, 0, lanes_b1);
    vstore8(b2, 0, lanes_b2);
    *tmax = best;
    hit->t = best;
    hit->primitive = prim;
    hit->u = lanes_b1[k];
    hit->v = lanes_b2[k];
    return true;
}

/* triangle_ray_space8 of the rows ROW(r) (r the corner coordinate's row, 3 k + axis). */
#define TRIANGLES_AT_ROWS(ROW, rt, limit, b1, b2, unsure)                                         \
    triangle_ray_space8(ROW(rt.kx) - rt.ox, ROW(rt.ky) - rt.oy, ROW(rt.kz) - rt.oz,                \
                        ROW(3 + rt.kx) - rt.ox, ROW(3 + rt.ky) - rt.oy, ROW(3 + rt.kz) - rt.oz,    \
                        ROW(6 + rt.kx) - rt.ox, ROW(6 + rt.ky) - rt.oy, ROW(6 + rt.kz) - rt.oz, rt, \
                        0.0f, limit, b1, b2, unsure)

/* Test the triangles first..first+count-1 of the triangle array (a leaf of triangles only):
 * the corner blocks it overlaps, 8 triangles at a time in vector code from 9 row loads, lanes
 * outside the leaf masked. In one process against one triangle's 9 coordinates after another
 * gathered 4 triangles at a time (200k incoherent rays): 1.06-1.19x from 2k to 1M triangles,
 * 1.09x on the 1M-triangle render of benchmarks/bench_meshes.py. */
inline bool intersect_triangle_run(const SceneData* scene, int first, int count, RayTri rt,
                                   bool any_hit, float* tmax, Hit* hit) {
    const int8 lane = (int8)(0, 1, 2, 3, 4, 5, 6, 7);
    int offset = first % CORNER_BLOCK;
    if (offset + count > CORNER_BLOCK && count <= CORNER_BLOCK) {
        /* a leaf across two blocks (53% of the leaves of the 1.31M-triangle scene of
         * benchmarks/bench_whole_process.py): one test of its triangles, each row from the two
         * blocks' rows turned into place, instead of a test of each block. That render, one
         * process, against a test of each block: 1.013-1.028x per CPU s (same image) */
        __global const float* rows = corner_row(scene, first - offset, 0);
        __global const float* next_rows = rows + BLOCK_ROWS * CORNER_BLOCK;
        int8 turn = (lane + offset) & 7, from_b = lane + offset >= CORNER_BLOCK;
#define STRADDLING_ROW(r)                                                                         \
    straddling_row(vload8(0, rows + 8 * (r)), vload8(0, next_rows + 8 * (r)), turn, from_b)
        float limit = hit_limit(*tmax, hit);
        float8 b1, b2;
        int8 unsure;
        float8 t = TRIANGLES_AT_ROWS(STRADDLING_ROW, rt, limit, &b1, &b2, &unsure);
#undef STRADDLING_ROW
        return settle_triangles8(scene, t, b1, b2, unsure, first + lane, lane < count, rt, limit,
                                 tmax, hit);
    }
    bool found = false;
    int end = first + count;
    for (int base = first - offset; base < end; base += CORNER_BLOCK) {
        __global const float* rows = corner_row(scene, base, 0);
#define BLOCK_ROW(r) vload8(0, rows + 8 * (r))
        float limit = hit_limit(*tmax, hit);
        float8 b1, b2;
        int8 unsure;
        float8 t = TRIANGLES_AT_ROWS(BLOCK_ROW, rt, limit, &b1, &b2, &unsure);
#undef BLOCK_ROW
        int8 index = base + lane;
        if (settle_triangles8(scene, t, b1, b2, unsure, index, (index >= first) & (index < end),
                              rt, limit, tmax, hit)) {
            found = true;
            if (any_hit) return true;
        }
    }
    return found;
}
#endif

/* The children of node n whose slots are set in `slots` (the ones a ray, or some lane of a
 * bundle, entered; slot_entry: the nearest entry; slot_lanes: the lanes that entered each, or
 * NULL for one ray): leaves listed, interior children sorted nearest first, and the memory of
 * both prefetched, so that it arrives while the leaves are tested (the traversal waits on
 * memory, not arithmetic, in large meshes). In one process, against no prefetch: nodes
 * 1.10-1.19x at 1M triangles (1.01-1.02x at 20k-50k); leaf corners on top 1.09-1.20x at
 * 200k-1M (0.98-1.01x at 2k-20k). One pass instead of a prefetch pass and a test pass:
 * 1.02-1.03x on the mesh render. */
typedef struct NodeChildren {
    int next[BVH_WIDTH], next_lanes[BVH_WIDTH];
    float next_entry[BVH_WIDTH];
    int kept;
    int leaf_first[BVH_WIDTH], leaf_count[BVH_WIDTH], leaf_lanes[BVH_WIDTH];
    int leaves;
} NodeChildren;

__attribute__((always_inline)) inline void sort_children(const SceneData* scene,
                                                         __global const BVHNode* n, int slots,
                                                         const float* slot_entry,
                                                         const int* slot_lanes,
                                                         NodeChildren* c) {
    c->kept = c->leaves = 0;
    for (; slots != 0; slots &= slots - 1) {
        int slot = 31 - clz(slots & -slots);
        int count = n->count[slot], child = n->child[slot];
        int bits = slot_lanes ? slot_lanes[slot] : 1;
        if (count > 0) {
            c->leaf_first[c->leaves] = child;
            c->leaf_count[c->leaves] = count;
            c->leaf_lanes[c->leaves++] = bits;
#ifdef HAS_TRIANGLES
            if (count & LEAF_TRIANGLE_RUN) {
                int last = child + (count & ~LEAF_TRIANGLE_RUN) - 1;
                prefetch_bytes(corner_row(scene, child - child % CORNER_BLOCK, 0),
                               corner_span(child, last));
            }
#endif
        } else {
            prefetch_bytes(&scene->nodes[child], sizeof(BVHNode));
            float e = slot_entry[slot];
            int j = c->kept++;
            for (; j > 0 && c->next_entry[j - 1] > e; --j) {
                c->next[j] = c->next[j - 1];
                c->next_lanes[j] = c->next_lanes[j - 1];
                c->next_entry[j] = c->next_entry[j - 1];
            }
            c->next[j] = child;
            c->next_lanes[j] = bits;
            c->next_entry[j] = e;
        }
    }
}

/* The traversal of the subtree under `root` for a ray whose closest hit so far is `hit`
 * (hit->primitive -1: none yet) within tmax: true if it found a closer one (with any_hit:
 * any). */
inline bool traverse_from(const SceneData* scene, int root, Ray ray, const BoxRay* box_ray,
                          RayTri rt, float tmax, bool any_hit, Hit* hit) {
    int stack[BVH_STACK_SIZE];
    float stack_entry[BVH_STACK_SIZE];
    int sp = 0;
    int node = root;
    bool found = false;
    for (;;) {
        __global const BVHNode* n = &scene->nodes[node];
        floatw entry_w;
        int mask = box_entries(n, box_ray, tmax, &entry_w);
        float entries[BVH_WIDTH];
        vstorew(entry_w, 0, entries);
        NodeChildren c;
        sort_children(scene, n, mask, entries, NULL, &c);
        for (int i = 0; i < c.leaves; ++i) {
            int count = c.leaf_count[i];
#ifdef HAS_TRIANGLES
            bool leaf_hit = (count & LEAF_TRIANGLE_RUN)
                                ? intersect_triangle_run(scene, c.leaf_first[i],
                                                         count & ~LEAF_TRIANGLE_RUN, rt, any_hit,
                                                         &tmax, hit)
                                : intersect_leaf(scene, c.leaf_first[i], count, ray, rt, any_hit,
                                                 &tmax, hit);
#else
            bool leaf_hit =
                intersect_leaf(scene, c.leaf_first[i], count, ray, rt, any_hit, &tmax, hit);
#endif
            if (leaf_hit) {
                found = true;
                if (any_hit) return true;
            }
        }
        /* a closer hit found in a leaf may rule out interior children */
        int k = c.kept;
        while (k > 0 && c.next_entry[k - 1] > tmax) --k;
        if (k > 0) {
            for (int j = k - 1; j > 0; --j) {
                if (sp < BVH_STACK_SIZE) {
                    stack_entry[sp] = c.next_entry[j];
                    stack[sp++] = c.next[j];
                }
            }
            node = c.next[0];
        } else {
            /* pop, skipping nodes entered beyond a hit found after they were pushed */
            do {
                if (sp == 0) return found;
                --sp;
            } while (stack_entry[sp] > tmax);
            node = stack[sp];
        }
    }
    return found;
}

/* Closest hit along the ray within (0, tmax), or any hit when any_hit is set. */
inline bool intersect_scene(const SceneData* scene, Ray ray, float tmax, bool any_hit, Hit* hit) {
    hit->primitive = -1;
    BoxRay box_ray = box_ray_setup(ray);
    return traverse_from(scene, 0, ray, &box_ray, ray_tri_setup(ray.origin, ray.dir), tmax,
                         any_hit, hit);
}

#ifdef RAY_SKIPS
/* The closest hit as intersect_scene, passing the primitives skip[0..count-1] while t <=
 * skip_t (kernels/media.cl, "Coincident boundaries"). */
inline bool intersect_scene_skipping(const SceneData* scene, Ray ray, float tmax,
                                     const int* skip, int count, float skip_t, Hit* hit) {
    hit->primitive = -1;
    BoxRay box_ray = box_ray_setup(ray);
    RayTri rt = ray_tri_setup(ray.origin, ray.dir);
    rt.skip_count = min(count, SKIP_MAX);
    rt.skip_t = skip_t;
    for (int i = 0; i < rt.skip_count; ++i) rt.skip[i] = skip[i];
    return traverse_from(scene, 0, ray, &box_ray, rt, tmax, false, hit);
}
#endif

/* Is the segment from origin along dir, of length dist, free of occluders? */
inline bool visible(const SceneData* scene, Ray ray, float dist) {
    Hit h;
    return !intersect_scene(scene, ray, dist, true, &h);
}

#ifdef TEST_KERNELS /* tests and benchmarks/bench_meshes.py build it; renders leave it out */
/* For tests: closest hit for a batch of rays (t = INF, primitive = -1 on a miss). */
__kernel void trace_rays(SCENE_ARGS, __global const float* origins,
                         __global const float* dirs, int count, int any_hit,
                         __global float* t_out, __global int* prim_out, __global float2* uv_out) {
    int i = get_global_id(0);
    if (i >= count) return;
    SCENE_INIT;
    Ray ray = {vload3(i, origins), vload3(i, dirs)};
    Hit h;
    bool ok = intersect_scene(&scene, ray, INF_F, any_hit != 0, &h);
    t_out[i] = ok ? h.t : INF_F;
    prim_out[i] = ok ? h.primitive : -1;
    uv_out[i] = ok ? (float2)(h.u, h.v) : (float2)(0.0f, 0.0f);
}

#ifdef HAS_TEXTURES
/* For tests: texture graph `root` at each ray's closest hit, at the Surface that surface_at
 * makes of it as the integrators do (0 on a miss). */
__kernel void texture_eval_rays(SCENE_ARGS, int root, __global const float* origins,
                                __global const float* dirs, int count, __global float* out) {
    int i = get_global_id(0);
    if (i >= count) return;
    SCENE_INIT;
    Ray ray = {vload3(i, origins), vload3(i, dirs)};
    Hit h;
    float3 value = (float3)(0.0f);
    if (intersect_scene(&scene, ray, INF_F, false, &h)) {
        Surface sf = surface_at(&scene, ray, h);
        value = texture_eval(&scene, root, &sf);
    }
    vstore3(value, i, out);
}
#endif
#endif
