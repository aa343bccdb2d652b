/* Bundles: up to BUNDLE_RAYS rays traced through the BVH together (pyrt/flatten.py sets
 * RAY_BUNDLES for scenes of triangles; pyrt/program.py bundle_rays sets BUNDLE_RAYS to the
 * device's float vector lanes, 16 with AVX-512, else 8). A work item of the scalar tracer owns
 * one pixel and takes its samples BUNDLE_RAYS at a time (kernels/accumulate.cl): their camera
 * rays leave one point in nearly one direction, and the shadow rays of their first hits run
 * from nearby points towards one light, so each bundle visits nearly the same nodes. A bundle
 * visits a node once for all its rays: each ray tests the node's child boxes as it would
 * alone, and the child ordering, prefetches and stack work, most of the one-ray traversal's
 * cost per node, are done once. A leaf's triangles are tested one at a time against all rays,
 * one ray per vector lane, or where few rays entered the leaf, ray by ray 8 triangles at a
 * time. 16 lanes against 8 (a pixel's 16 samples in one bundle instead of two; one process,
 * best of 9, same hits): camera rays 2.12x the one-ray traversal against 1.78x, their shadow
 * rays 1.63x against 1.49x, the 1M-triangle render of benchmarks/bench_meshes.py 1.10x.
 *
 * Each lane gets the hit intersect_scene (kernels/bvh.cl) gives its ray alone. A lane takes
 * part in a node only where its own box test admits it; box and triangle tests are that
 * kernel's arithmetic, lane by lane; and ties go to the lowest primitive (hit_limit,
 * keep_hit), so the order of the visits does not matter. A sample's image is then the same
 * whatever samples share its bundle, as in any split into passes. Rays that disagree on
 * their directions' signs take each their own near planes in the box tests (the shadow rays
 * of a pixel's first hits towards points of an area light above them mostly do: on the
 * 1.31M-triangle render of benchmarks/bench_whole_process.py, against such bundles traced ray
 * by ray, 1.09-1.11x on a quiet machine, not resolved under load: benchmarks/README.md); rays
 * that disagree on the triangle test's axis permutation go ray by ray. */

#ifdef RAY_BUNDLES

/* A leaf of n triangles that fewer than n / BUNDLE_SPARSE_LEAVES of the lanes entered is tested
 * ray by ray, 8 triangles at a time, instead of triangle by triangle against all lanes. On the
 * camera rays of benchmarks/bench_meshes.py's render (1M triangles, one process, best of 9),
 * against one ray at a time: 1.46x with 3, 1.40x with 2, 1.32x with 1, 1.36x with every leaf
 * ray by ray. */
#define BUNDLE_SPARSE_LEAVES 3

/* The larger of a and b, lane by lane (fmax, which 16-lane vectors cannot call). */
#define MAX_LANES(a, b) ((a) > (b) ? (a) : (b))

/* The lanes whose bit is set in `bits`, as a vector mask. */
inline intb lanes_of_bits(int bits) { return ((intb)(bits) & LANE_BITS) != 0; }

/* The per-ray set-up of box_ray_setup and ray_tri_setup, lane by lane. */
typedef struct BundleTri {
    floatb sx, sy, sz; /* the shear, named as TRIANGLE_EDGE_FUNCTIONS reads it */
} BundleTri;

typedef struct Bundle {
    floatb tri_ox, tri_oy, tri_oz; /* origins in the permuted axes of the triangle test */
    BundleTri rt;
    int near_x, near_y, near_z; /* shared: 0 where lo is the near plane (all 0 if mixed) */
    /* lanes whose 1 / direction is negative on an axis (hi their near plane), where the lanes
     * disagree: then each lane's box test takes its own near planes */
    int mixed_signs, negative_x, negative_y, negative_z;
    int kx, ky, kz;             /* shared axis permutation */
    /* each lane's origin and 1 / direction, for box tests lane by lane */
    float lane_bx[BUNDLE_RAYS], lane_by[BUNDLE_RAYS], lane_bz[BUNDLE_RAYS];
    float lane_ix[BUNDLE_RAYS], lane_iy[BUNDLE_RAYS], lane_iz[BUNDLE_RAYS];
    /* each lane's shear and permuted origin, for leaves tested ray by ray (lane_ray_tri) */
    float lane_sx[BUNDLE_RAYS], lane_sy[BUNDLE_RAYS], lane_sz[BUNDLE_RAYS];
    float lane_ox[BUNDLE_RAYS], lane_oy[BUNDLE_RAYS], lane_oz[BUNDLE_RAYS];
} Bundle;

/* ray_tri_setup's result for lane k. */
inline RayTri lane_ray_tri(const Bundle* b, int k) {
    RayTri rt = {b->kx, b->ky, b->kz, b->lane_sx[k], b->lane_sy[k], b->lane_sz[k],
                 b->lane_ox[k], b->lane_oy[k], b->lane_oz[k]};
    return rt;
}

/* Component k (0-2) of the rows x, y, z. */
inline floatb row_of(int k, floatb x, floatb y, floatb z) { return k == 0 ? x : (k == 1 ? y : z); }

/* Is a lane mask all lanes (1) or none (0)? Else -1. */
inline int all_or_none(int bits) {
    return bits == (1 << BUNDLE_RAYS) - 1 ? 1 : (bits == 0 ? 0 : -1);
}

/* The bundle of rays[0..count-1] (lanes from count on repeat the last ray, and are left out
 * by the caller's lane bits); false if the rays do not agree on signs and permutation. The
 * set-up of box_ray_setup and ray_tri_setup, in vector code with the same arithmetic. */
inline bool bundle_setup(const Ray* rays, int count, Bundle* b) {
    float dx[BUNDLE_RAYS], dy[BUNDLE_RAYS], dz[BUNDLE_RAYS];
    for (int k = 0; k < BUNDLE_RAYS; ++k) {
        Ray r = rays[min(k, count - 1)];
        b->lane_bx[k] = r.origin.x;
        b->lane_by[k] = r.origin.y;
        b->lane_bz[k] = r.origin.z;
        dx[k] = r.dir.x;
        dy[k] = r.dir.y;
        dz[k] = r.dir.z;
    }
    floatb d_x = vloadb(0, dx), d_y = vloadb(0, dy), d_z = vloadb(0, dz);
    floatb ix = 1.0f / d_x, iy = 1.0f / d_y, iz = 1.0f / d_z;
    /* the lanes' signs of 1 / d, as box_ray_setup's signbit (lanes past count repeat a ray) */
    int all = (1 << BUNDLE_RAYS) - 1;
    b->negative_x = lane_maskb(as_intb(ix) < 0);
    b->negative_y = lane_maskb(as_intb(iy) < 0);
    b->negative_z = lane_maskb(as_intb(iz) < 0);
    b->near_x = b->negative_x == all;
    b->near_y = b->negative_y == all;
    b->near_z = b->negative_z == all;
    b->mixed_signs = all_or_none(b->negative_x) < 0 || all_or_none(b->negative_y) < 0 ||
                     all_or_none(b->negative_z) < 0;
    if (b->mixed_signs) b->near_x = b->near_y = b->near_z = 0;
    /* the dominant axis, as ray_tri_setup picks it */
    floatb ax = abs_lanes(d_x), ay = abs_lanes(d_y), az = abs_lanes(d_z);
    intb x_over_y = ax > ay;
    int z_is_x = all_or_none(lane_maskb(x_over_y & (ax > az)));
    int z_is_y = all_or_none(lane_maskb(~x_over_y & (ay > az)));
    if (z_is_x < 0 || z_is_y < 0) return false;
    b->kz = z_is_x ? 0 : (z_is_y ? 1 : 2);
    b->kx = b->kz == 2 ? 0 : b->kz + 1;
    b->ky = b->kx == 2 ? 0 : b->kx + 1;
    floatb d_kz = row_of(b->kz, d_x, d_y, d_z);
    int negative = all_or_none(lane_maskb(d_kz < 0.0f));
    if (negative < 0) return false;
    if (negative) { /* keep the winding: a mirrored frame swaps x and y */
        int tmp = b->kx;
        b->kx = b->ky;
        b->ky = tmp;
    }
    floatb ox = vloadb(0, b->lane_bx), oy = vloadb(0, b->lane_by), oz = vloadb(0, b->lane_bz);
    b->rt.sx = row_of(b->kx, d_x, d_y, d_z) / d_kz;
    b->rt.sy = row_of(b->ky, d_x, d_y, d_z) / d_kz;
    b->rt.sz = 1.0f / d_kz;
    b->tri_ox = row_of(b->kx, ox, oy, oz);
    b->tri_oy = row_of(b->ky, ox, oy, oz);
    b->tri_oz = row_of(b->kz, ox, oy, oz);
    vstoreb(ix, 0, b->lane_ix);
    vstoreb(iy, 0, b->lane_iy);
    vstoreb(iz, 0, b->lane_iz);
    vstoreb(b->rt.sx, 0, b->lane_sx);
    vstoreb(b->rt.sy, 0, b->lane_sy);
    vstoreb(b->rt.sz, 0, b->lane_sz);
    vstoreb(b->tri_ox, 0, b->lane_ox);
    vstoreb(b->tri_oy, 0, b->lane_oy);
    vstoreb(b->tri_oz, 0, b->lane_oz);
    return true;
}

/* The closest hits so far, lane by lane (prim -1: none yet). */
typedef struct BundleHits {
    floatb t, u, v;
    intb prim;
} BundleHits;

/* triangle_ray_space for one triangle (its corners' rows in `c`, CORNER_BLOCK apart) and every
 * lane's ray: t where the lane's ray hits it within (0, limit), else INF. */
inline floatb triangle_bundle(__global const float* c, const Bundle* b, floatb limit, floatb* b1,
                              floatb* b2) {
#pragma OPENCL FP_CONTRACT OFF
    const BundleTri rt = b->rt;
    int x = b->kx * CORNER_BLOCK, y = b->ky * CORNER_BLOCK, z = b->kz * CORNER_BLOCK;
    int next = 3 * CORNER_BLOCK;
    floatb ax = c[x] - b->tri_ox, ay = c[y] - b->tri_oy, az = c[z] - b->tri_oz;
    floatb bx = c[next + x] - b->tri_ox, by = c[next + y] - b->tri_oy;
    floatb bz = c[next + z] - b->tri_oz;
    floatb cx = c[2 * next + x] - b->tri_ox, cy = c[2 * next + y] - b->tri_oy;
    floatb cz = c[2 * next + z] - b->tri_oz;
    TRIANGLE_EDGE_FUNCTIONS(floatb);
    intb outside = ((e0 < 0.0f) | (e1 < 0.0f) | (e2 < 0.0f)) & ((e0 > 0.0f) | (e1 > 0.0f) | (e2 > 0.0f));
    if (lane_maskb(outside) == (1 << BUNDLE_RAYS) - 1) { /* mostly: skip the division */
        *b1 = *b2 = (floatb)(0.0f);
        return (floatb)(INF_F);
    }
    floatb det = e0 + e1 + e2;
    floatb inv_det = 1.0f / det;
    floatb t = (rt.sz * (e0 * az + e1 * bz + e2 * cz)) * inv_det;
    intb ok = ~outside & (det != 0.0f) & (t > 0.0f) & (t < limit);
    *b1 = e1 * inv_det;
    *b2 = e2 * inv_det;
    floatb hit_t = ok ? t : (floatb)(INF_F);
    if (lane_maskb(ok)) {
        /* hits that may lie behind their ray's origin: settled exactly, as the one-ray test
         * settles them (triangle_ahead) */
        TRIANGLE_T_ERROR(floatb, abs_lanes, MAX_LANES);
        int unsure = lane_maskb(ok & (t <= 2.0f * t_error));
        if (unsure) {
            float lanes_t[BUNDLE_RAYS];
            vstoreb(hit_t, 0, lanes_t);
            for (; unsure != 0; unsure &= unsure - 1) {
                int k = 31 - clz(unsure & -unsure);
                if (!triangle_ahead(c, CORNER_BLOCK, lane_ray_tri(b, k))) lanes_t[k] = INF_F;
            }
            hit_t = vloadb(0, lanes_t);
        }
    }
    return hit_t;
}

/* hit_limit, lane by lane. */
inline floatb bundle_limit(const BundleHits* h) {
    /* nextafter towards INF, for the positive finite t of a hit */
    return h->prim >= 0 ? as_floatb(as_intb(h->t) + 1) : h->t;
}

/* Keep the hits of primitive `prim` at t (INF where none) in the lanes `lanes` (vector mask)
 * where keep_hit would; returns the bits of the lanes that took it. */
inline int bundle_keep(BundleHits* h, intb lanes, floatb t, floatb u, floatb v, int prim) {
    intb take = lanes & (t < INF_F) & ((t < h->t) | ((intb)(prim) < h->prim));
    h->t = take ? t : h->t;
    h->u = take ? u : h->u;
    h->v = take ? v : h->v;
    h->prim = take ? (intb)(prim) : h->prim;
    return lane_maskb(take);
}

/* The primitives of a leaf slot against the lanes `bits`; returns the lanes that hit one. */
inline int intersect_leaf_bundle(const SceneData* scene, const Ray* rays, const Bundle* b,
                                 int first, int count, int bits, BundleHits* h) {
    intb lanes = lanes_of_bits(bits);
    int hit_bits = 0;
    bool run = (count & LEAF_TRIANGLE_RUN) != 0;
    count &= ~LEAF_TRIANGLE_RUN;
#ifdef HAS_TRIANGLES
    if (run && popcount(bits) * BUNDLE_SPARSE_LEAVES < count) {
        /* few of the lanes entered: each lane's ray against the leaf's triangles 8 at a time,
         * intersect_triangle_run as the scalar traversal does it */
        float t_l[BUNDLE_RAYS], u_l[BUNDLE_RAYS], v_l[BUNDLE_RAYS];
        int prim_l[BUNDLE_RAYS];
        vstoreb(h->t, 0, t_l);
        vstoreb(h->u, 0, u_l);
        vstoreb(h->v, 0, v_l);
        vstoreb(h->prim, 0, prim_l);
        for (int rest = bits; rest != 0; rest &= rest - 1) {
            int k = 31 - clz(rest & -rest);
            Hit lane_hit = {t_l[k], prim_l[k], u_l[k], v_l[k]};
            if (intersect_triangle_run(scene, first, count, lane_ray_tri(b, k), false, &t_l[k],
                                       &lane_hit)) {
                hit_bits |= 1 << k;
                prim_l[k] = lane_hit.primitive;
                u_l[k] = lane_hit.u;
                v_l[k] = lane_hit.v;
            }
        }
        h->t = vloadb(0, t_l);
        h->u = vloadb(0, u_l);
        h->v = vloadb(0, v_l);
        h->prim = vloadb_int(0, prim_l);
        return hit_bits;
    }
#endif
    for (int i = first; i < first + count; ++i) {
        int prim = run ? scene->shape_count + i : scene->primitive_index[i];
        if (prim >= scene->shape_count) {
            floatb u, v;
            floatb limit = bundle_limit(h);
            floatb t = triangle_bundle(corner_row(scene, prim - scene->shape_count, 0), b,
                                       limit, &u, &v);
            hit_bits |= bundle_keep(h, lanes, t, u, v, prim);
        } else {
#ifdef HAS_SHAPES
            /* analytic shapes are few in scenes of triangles: ray by ray */
            float t_l[BUNDLE_RAYS], u_l[BUNDLE_RAYS], v_l[BUNDLE_RAYS];
            float limit_l[BUNDLE_RAYS];
            vstoreb(bundle_limit(h), 0, limit_l);
            for (int k = 0; k < BUNDLE_RAYS; ++k) {
                t_l[k] = INF_F;
                u_l[k] = v_l[k] = 0.0f;
                float t, u, v;
                if (((bits >> k) & 1) &&
                    intersect_shape(&scene->shapes[prim], rays[k], 0.0f, limit_l[k], &t, &u, &v)) {
                    t_l[k] = t;
                    u_l[k] = u;
                    v_l[k] = v;
                }
            }
            hit_bits |= bundle_keep(h, lanes, vloadb(0, t_l), vloadb(0, u_l), vloadb(0, v_l), prim);
#endif
        }
    }
    return hit_bits;
}

/* A bundle's box tests gathered per child slot (child_lanes: the bits of the lanes that entered
 * it; child_entry: their nearest entry) as sort_children's input (kernels/bvh.cl). */
__attribute__((always_inline)) inline void sort_bundle_children(const SceneData* scene,
                                                                __global const BVHNode* n,
                                                                intw child_lanes,
                                                                floatw child_entry,
                                                                NodeChildren* c) {
    int slot_lanes[BVH_WIDTH];
    float slot_entry[BVH_WIDTH];
    vstorew(child_lanes, 0, slot_lanes);
    vstorew(child_entry, 0, slot_entry);
    sort_children(scene, n, lane_mask(child_lanes != 0), slot_entry, slot_lanes, c);
}

/* A bundle traversal's stack: nodes, the lanes that entered each, the nearest of their
 * entries. */
typedef struct BundleStack {
    int node[BVH_STACK_SIZE], lanes[BVH_STACK_SIZE];
    float entry[BVH_STACK_SIZE];
    int size;
} BundleStack;

/* The next node and its lanes: the nearest interior child within `reach` (the farthest hit of
 * the lanes still searching), the others pushed; else the top of the stack still within reach
 * with a lane of `live`. False when there is none. */
__attribute__((always_inline)) inline bool next_node(BundleStack* s, NodeChildren* c, float reach,
                                                     int live, int* node, int* node_lanes) {
    int kept = c->kept;
    while (kept > 0 && c->next_entry[kept - 1] > reach) --kept;
    if (kept > 0) {
        for (int j = kept - 1; j > 0; --j) {
            if (s->size < BVH_STACK_SIZE) {
                s->entry[s->size] = c->next_entry[j];
                s->lanes[s->size] = c->next_lanes[j];
                s->node[s->size++] = c->next[j];
            }
        }
        *node = c->next[0];
        *node_lanes = c->next_lanes[0] & live;
        return true;
    }
    do {
        if (s->size == 0) return false;
        --s->size;
    } while (s->entry[s->size] > reach || (s->lanes[s->size] & live) == 0);
    *node = s->node[s->size];
    *node_lanes = s->lanes[s->size] & live;
    return true;
}

/* Lane k's box_inside on a node's planes (its near ones first), gathered per child: the
 * lane's bit in child_lanes and its entry into child_entry's nearest. */
__attribute__((always_inline)) inline void bundle_lane_box(const Bundle* b, int k, floatw near_x,
                                                           floatw near_y, floatw near_z,
                                                           floatw far_x, floatw far_y,
                                                           floatw far_z, float tmax,
                                                           intw* child_lanes,
                                                           floatw* child_entry) {
    floatw ox = (floatw)(b->lane_bx[k]), oy = (floatw)(b->lane_by[k]);
    floatw oz = (floatw)(b->lane_bz[k]);
    floatw ix = (floatw)(b->lane_ix[k]), iy = (floatw)(b->lane_iy[k]);
    floatw iz = (floatw)(b->lane_iz[k]);
    floatw nx = (near_x - ox) * ix, ny = (near_y - oy) * iy, nz = (near_z - oz) * iz;
    floatw fx = (far_x - ox) * ix, fy = (far_y - oy) * iy, fz = (far_z - oz) * iz;
    floatw entry = max_keep(nz, max_keep(ny, max_keep(nx, (floatw)(0.0f))));
    floatw leave = min_keep(fz, min_keep(fy, min_keep(fx, (floatw)(tmax))));
    intw inside = entry <= leave * 1.0000004f;
    *child_lanes |= inside & (intw)(1 << k);
    *child_entry = select(*child_entry, min_keep(entry, *child_entry), inside);
}

/* Closest hits (or, with any_hit, whether there is any) of the lanes `live` (bits) within
 * (0, tmax); returns the bits of the lanes that hit. */
inline int intersect_bundle(const SceneData* scene, const Ray* rays, const Bundle* b, int live,
                            floatb tmax, bool any_hit, BundleHits* h) {
    h->t = tmax;
    h->u = h->v = (floatb)(0.0f);
    h->prim = (intb)(-1);
    int found = 0;
    BundleStack stack;
    stack.size = 0;
    int node = 0, node_lanes = live;
    for (;;) {
        __global const BVHNode* n = &scene->nodes[node];
        /* Each lane in the node tests all children's boxes at once, as the one-ray traversal
         * does (box_inside's arithmetic: the same decisions), and the results are gathered per
         * child. Against every child's box tested against all lanes in one vector (8 then), without
         * branches: camera rays 1.54x against 1.46x the one-ray traversal, their shadow rays
         * 1.30x against 1.21x, the 1M-triangle render 1.03-1.06x (one process). The lanes
         * share their near planes, so the node's planes are loaded once for all: then 1.69x
         * and 1.55x against 1.58x and 1.43x. */
        __global const float* planes[2] = {&n->lo[0][0], &n->hi[0][0]};
        floatw near_x = vloadw(0, planes[b->near_x]), far_x = vloadw(0, planes[1 - b->near_x]);
        floatw near_y = vloadw(1, planes[b->near_y]), far_y = vloadw(1, planes[1 - b->near_y]);
        floatw near_z = vloadw(2, planes[b->near_z]), far_z = vloadw(2, planes[1 - b->near_z]);
        float lane_t[BUNDLE_RAYS];
        vstoreb(h->t, 0, lane_t);
        intw child_lanes = (intw)(0);
        floatw child_entry = (floatw)(INF_F);
        if (b->mixed_signs) { /* near and far planes (lo and hi here) by each lane's signs */
            for (int rest = node_lanes; rest != 0; rest &= rest - 1) {
                int k = 31 - clz(rest & -rest);
                bool nx = (b->negative_x >> k) & 1, ny = (b->negative_y >> k) & 1;
                bool nz = (b->negative_z >> k) & 1;
                bundle_lane_box(b, k, nx ? far_x : near_x, ny ? far_y : near_y,
                                nz ? far_z : near_z, nx ? near_x : far_x, ny ? near_y : far_y,
                                nz ? near_z : far_z, lane_t[k], &child_lanes, &child_entry);
            }
        } else {
            for (int rest = node_lanes; rest != 0; rest &= rest - 1) {
                int k = 31 - clz(rest & -rest);
                bundle_lane_box(b, k, near_x, near_y, near_z, far_x, far_y, far_z, lane_t[k],
                                &child_lanes, &child_entry);
            }
        }
        NodeChildren c;
        sort_bundle_children(scene, n, child_lanes, child_entry, &c);
        for (int i = 0; i < c.leaves; ++i) {
            int bits = c.leaf_lanes[i] & live;
            if (bits == 0) continue;
            found |= intersect_leaf_bundle(scene, rays, b, c.leaf_first[i], c.leaf_count[i],
                                           bits, h);
            if (any_hit) {
                live &= ~found; /* an occluded lane is done */
                if (live == 0) return found;
            }
        }
        float reach = bundle_max(lanes_of_bits(live) ? h->t : (floatb)(-INF_F));
        if (!next_node(&stack, &c, reach, live, &node, &node_lanes)) return found;
    }
}

/* Closest hits of rays[0..count-1], as intersect_scene would give them one by one; returns
 * the bits of the rays that hit. */
inline int intersect_rays(const SceneData* scene, const Ray* rays, int count, Hit* hits) {
    Bundle b;
    int found = 0;
    if (count > 1 && bundle_setup(rays, count, &b)) {
        BundleHits h;
        found = intersect_bundle(scene, rays, &b, (1 << count) - 1, (floatb)(INF_F), false, &h);
        float t[BUNDLE_RAYS], u[BUNDLE_RAYS], v[BUNDLE_RAYS];
        int prim[BUNDLE_RAYS];
        vstoreb(h.t, 0, t);
        vstoreb(h.u, 0, u);
        vstoreb(h.v, 0, v);
        vstoreb(h.prim, 0, prim);
        for (int k = 0; k < count; ++k) {
            hits[k].t = t[k];
            hits[k].primitive = prim[k];
            hits[k].u = u[k];
            hits[k].v = v[k];
        }
    } else {
        for (int k = 0; k < count; ++k) {
            if (intersect_scene(scene, rays[k], INF_F, false, &hits[k])) found |= 1 << k;
        }
    }
    return found;
}

/* Which of the segments rays[k] (of length max_t[k]) for the lanes `live` are blocked; the
 * lanes of visible() with the distances as it is given them. */
inline int occluded_rays(const SceneData* scene, const Ray* rays, const float* max_t, int live) {
    if (live == 0) return 0;
    int count = 32 - clz(live);
    /* lanes not asked about repeat a live ray, so that they do not split the bundle */
    Ray bundle_rays[BUNDLE_RAYS];
    int first_live = 31 - clz(live & -live);
    for (int k = 0; k < BUNDLE_RAYS; ++k) bundle_rays[k] = rays[((live >> k) & 1) ? k : first_live];
    Bundle b;
    if (popcount(live) > 1 && bundle_setup(bundle_rays, count, &b)) {
        float tmax[BUNDLE_RAYS];
        for (int k = 0; k < BUNDLE_RAYS; ++k) tmax[k] = ((live >> k) & 1) ? max_t[k] : 0.0f;
        BundleHits h;
        return intersect_bundle(scene, bundle_rays, &b, live, vloadb(0, tmax), true, &h);
    }
    int blocked = 0;
    for (int k = 0; k < count; ++k) {
        if (((live >> k) & 1) && !visible(scene, rays[k], max_t[k])) blocked |= 1 << k;
    }
    return blocked;
}

/* Loose bundles: rays that start near each other whatever their directions, as the bounce rays
 * of a pixel's first hits. Every ray must descend through the nodes around its origin (it
 * enters their boxes at 0); rays with nearby origins do that together, each ray with its own
 * box and triangle tests (the one-ray traversal's: the same hits) but one node visit, child
 * ordering and stack for all; below a node that fewer than LOOSE_MIN_LANES rays entered, each
 * goes on alone (traverse_from). On the 1M-triangle render of benchmarks/bench_meshes.py,
 * against tracing the bounce rays one by one (one process, same image): 1.03-1.05x with 2 or
 * 3, 1.03x with 5. */
#define LOOSE_MIN_LANES 2

/* Closest hits of rays[0..count-1]; returns the bits of the rays that hit. */
inline int intersect_loose(const SceneData* scene, const Ray* rays, int count, Hit* hits) {
    BoxRay box[BUNDLE_RAYS];
    RayTri rt[BUNDLE_RAYS];
    float t[BUNDLE_RAYS]; /* each lane's closest hit so far; -INF for lanes past count */
    for (int k = count; k < BUNDLE_RAYS; ++k) t[k] = -INF_F;
    for (int k = 0; k < count; ++k) {
        box[k] = box_ray_setup(rays[k]);
        rt[k] = ray_tri_setup(rays[k].origin, rays[k].dir);
        t[k] = INF_F;
        hits[k].primitive = -1;
    }
    int found = 0;
    int all = (1 << count) - 1;
    BundleStack stack;
    stack.size = 0;
    int node = 0, node_lanes = all;
    for (;;) {
        NodeChildren c;
        c.kept = 0;
        if (popcount(node_lanes) < LOOSE_MIN_LANES) {
            for (int rest = node_lanes; rest != 0; rest &= rest - 1) {
                int k = 31 - clz(rest & -rest);
                if (traverse_from(scene, node, rays[k], &box[k], rt[k], t[k], false, &hits[k])) {
                    found |= 1 << k;
                    t[k] = hits[k].t;
                }
            }
        } else {
            __global const BVHNode* n = &scene->nodes[node];
            intw child_lanes = (intw)(0);
            floatw child_entry = (floatw)(INF_F);
            for (int rest = node_lanes; rest != 0; rest &= rest - 1) {
                int k = 31 - clz(rest & -rest);
                floatw entry;
                intw inside = box_inside(n, &box[k], t[k], &entry);
                child_lanes |= inside & (intw)(1 << k);
                child_entry = select(child_entry, min_keep(entry, child_entry), inside);
            }
            sort_bundle_children(scene, n, child_lanes, child_entry, &c);
            for (int i = 0; i < c.leaves; ++i) {
                int first = c.leaf_first[i], size = c.leaf_count[i];
                for (int rest = c.leaf_lanes[i]; rest != 0; rest &= rest - 1) {
                    int k = 31 - clz(rest & -rest);
#ifdef HAS_TRIANGLES
                    bool hit = (size & LEAF_TRIANGLE_RUN)
                                   ? intersect_triangle_run(scene, first, size & ~LEAF_TRIANGLE_RUN,
                                                            rt[k], false, &t[k], &hits[k])
                                   : intersect_leaf(scene, first, size, rays[k], rt[k], false,
                                                    &t[k], &hits[k]);
#else
                    bool hit =
                        intersect_leaf(scene, first, size, rays[k], rt[k], false, &t[k], &hits[k]);
#endif
                    if (hit) found |= 1 << k;
                }
            }
        }
        /* in vector code: a loop over the lanes is a chain of 16 dependent maxima per node
         * (1.01-1.02x on the 1M-triangle render) */
        float reach = bundle_max(vloadb(0, t));
        if (!next_node(&stack, &c, reach, all, &node, &node_lanes)) return found;
    }
}

#ifdef TEST_KERNELS /* tests/test_bundles.py: trace_rays, BUNDLE_RAYS consecutive rays an item */
__kernel void trace_rays_bundle(SCENE_ARGS, __global const float* origins,
                                __global const float* dirs, int count, int any_hit,
                                __global float* t_out, __global int* prim_out,
                                __global float2* uv_out) {
    int first = get_global_id(0) * BUNDLE_RAYS;
    if (first >= count) return;
    SCENE_INIT;
    int n = min(BUNDLE_RAYS, count - first);
    Ray rays[BUNDLE_RAYS];
    for (int k = 0; k < n; ++k) rays[k] = (Ray){vload3(first + k, origins), vload3(first + k, dirs)};
    if (any_hit == 1) {
        float max_t[BUNDLE_RAYS];
        for (int k = 0; k < BUNDLE_RAYS; ++k) max_t[k] = INF_F;
        int blocked = occluded_rays(&scene, rays, max_t, (1 << n) - 1);
        for (int k = 0; k < n; ++k) {
            bool hit = (blocked >> k) & 1;
            t_out[first + k] = hit ? 0.0f : INF_F;
            prim_out[first + k] = hit ? 0 : -1;
            uv_out[first + k] = (float2)(0.0f, 0.0f);
        }
        return;
    }
    Hit hits[BUNDLE_RAYS];
    /* any_hit 2: closest hits through a loose bundle */
    int found = any_hit == 2 ? intersect_loose(&scene, rays, n, hits)
                             : intersect_rays(&scene, rays, n, hits);
    for (int k = 0; k < n; ++k) {
        bool hit = (found >> k) & 1;
        t_out[first + k] = hit ? hits[k].t : INF_F;
        prim_out[first + k] = hit ? hits[k].primitive : -1;
        uv_out[first + k] = hit ? (float2)(hits[k].u, hits[k].v) : (float2)(0.0f, 0.0f);
    }
}
#endif

#endif /* RAY_BUNDLES */
