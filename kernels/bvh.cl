/* BVH traversal: a two-wide tree whose nodes hold both children's boxes (pyrt/bvh.py builds
 * it). Closest-hit visits the nearer child first and pushes the farther one with its entry
 * distance, so it is skipped on the way back when a closer hit was found meanwhile; any-hit
 * (shadow rays) returns at the first hit. 64 stack entries cover any tree the builder makes:
 * from depth pyrt.bvh.MEDIAN_DEPTH = 32 on it splits in halves, so its depth is below 32 + 31.
 * (Measured on PoCL: this branchy form with small arrays runs ~50x faster than a select-based
 * rewrite with scalars, which PoCL's work-group vectorizer turns into very slow code.) */

#define BVH_STACK_SIZE 64

/* Entry distance of the ray into a box, or INF when it misses within (0, tmax). */
inline float box_entry(float3 lo, float3 hi, float3 origin, float3 inv_dir, float tmax,
                       bool axis_parallel) {
    float3 t0 = (lo - origin) * inv_dir;
    float3 t1 = (hi - origin) * inv_dir;
    /* a ray in a slab's boundary plane with a zero direction component gives 0 * inf = NaN;
     * it stays in that (closed) slab for every t, so the axis must not constrain it (only
     * rays with a zero component can get there: a branch, not selects, for all others) */
    if (axis_parallel) {
        t0 = select(t0, -inv_dir, isnan(t0));
        t1 = select(t1, inv_dir, isnan(t1));
    }
    float3 tn = fmin(t0, t1), tf = fmax(t0, t1);
    float enter = fmax(fmax(tn.x, tn.y), fmax(tn.z, 0.0f));
    /* 1 + 2 gamma(3) keeps the slab test conservative under rounding (pbrt's bound) */
    float leave = fmin(fmin(tf.x, tf.y), fmin(tf.z, tmax)) * 1.0000004f;
    return enter <= leave ? enter : INF_F;
}

/* Test the primitives first..first+count-1 of the leaf order; tmax shrinks to each closer hit. */
inline bool intersect_leaf(const SceneData* scene, int first, int count, Ray ray, RayTri rt,
                           bool any_hit, float* tmax, Hit* hit) {
    bool found = false;
    for (int i = first; i < first + count; ++i) {
        int prim = scene->primitive_index[i];
        float t, u, v;
        bool ok = false;
#ifdef HAS_SHAPES
        if (prim < scene->shape_count) {
            ok = intersect_shape(&scene->shapes[prim], ray, 0.0f, *tmax, &t, &u, &v);
        } else
#endif
        {
#ifdef HAS_TRIANGLES
            __global const Triangle* tri = &scene->triangles[prim - scene->shape_count];
            ok = intersect_triangle_indexed(scene->positions, tri->v[0], tri->v[1], tri->v[2], rt, 0.0f,
                                            *tmax, &t, &u, &v);
#endif
        }
        if (ok) {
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

/* Closest hit along the ray within (0, tmax), or any hit when any_hit is set. */
inline bool intersect_scene(const SceneData* scene, Ray ray, float tmax, bool any_hit, Hit* hit) {
    float3 inv_dir = 1.0f / ray.dir; /* +-inf for axis-parallel rays is what the slab test wants */
    bool axis_parallel = ray.dir.x == 0.0f || ray.dir.y == 0.0f || ray.dir.z == 0.0f;
    RayTri rt = ray_tri_setup(ray.origin, ray.dir);
    int stack[BVH_STACK_SIZE];
    float stack_entry[BVH_STACK_SIZE];
    int sp = 0;
    int node = 0;
    bool found = false;
    for (;;) {
        __global const BVHNode* n = &scene->nodes[node];
        float t0 = n->count0 < 0 ? INF_F : box_entry(V3(n->lo0), V3(n->hi0), ray.origin, inv_dir, tmax, axis_parallel);
        float t1 = n->count1 < 0 ? INF_F : box_entry(V3(n->lo1), V3(n->hi1), ray.origin, inv_dir, tmax, axis_parallel);
        int children[2] = {n->child0, n->child1};
        int counts[2] = {n->count0, n->count1};
        float entries[2] = {t0, t1};
        bool descend[2] = {false, false};
        for (int side = 0; side < 2; ++side) {
            if (entries[side] == INF_F) continue; /* missed, or an empty slot */
            if (counts[side] == 0) {
                descend[side] = true;
                continue;
            }
            if (intersect_leaf(scene, children[side], counts[side], ray, rt, any_hit, &tmax, hit)) {
                found = true;
                if (any_hit) return true;
            }
        }
        /* a closer hit found in a leaf may rule out the interior sibling */
        bool go0 = descend[0] && entries[0] <= tmax, go1 = descend[1] && entries[1] <= tmax;
        if (go0 && go1) {
            int near = entries[0] <= entries[1] ? 0 : 1;
            if (sp < BVH_STACK_SIZE) {
                stack_entry[sp] = entries[1 - near];
                stack[sp++] = children[1 - near];
            }
            node = children[near];
        } else if (go0) {
            node = children[0];
        } else if (go1) {
            node = children[1];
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
#endif
