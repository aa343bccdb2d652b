/* Packet path tracing for scenes of a few analytic shapes (pyrt/flatten.py sets PACKET_PATHS):
 * a work item traces the paths of PACKET_LANES neighbouring pixels in lockstep, one vertex at
 * a time. The rays of all live paths are intersected together, each shape against all lanes
 * with vector operations (brute force: such scenes need no BVH), and so are the shadow rays,
 * in the same pass over the shapes as the rays of the next vertices; the shading in between
 * is the scalar path_step of kernels/path.cl, lane by lane. PoCL runs one path per work item
 * in scalar code, so this is what puts the CPU's SIMD lanes to work on the intersections,
 * which are most of the time in such scenes. */

#ifdef PACKET_PATHS

#if PACKET_LANES != 8
#error "PACKET_LANES must be 8" /* the lanes of kernels/common.h's floatb, one path a lane */
#endif

/* Rays of the lanes, component by component. */
typedef struct RayPacket {
    floatb ox, oy, oz, dx, dy, dz;
} RayPacket;

/* What masked lanes trace (with tmax < 0, so nothing is hit): any finite ray. */
#define NO_RAY ((Ray){(float3)(0.0f), (float3)(1.0f, 0.0f, 0.0f)})

/* intersect_packet's results as one value per lane. */
inline void packet_store_hits(floatb t, floatb u, floatb v, intb shape, float* t_lane,
                              float* u_lane, float* v_lane, int* shape_lane) {
    vstoreb(t, 0, t_lane);
    vstoreb(u, 0, u_lane);
    vstoreb(v, 0, v_lane);
    vstoreb(shape, 0, shape_lane);
}

/* Rows x, y, z of eight 3-vectors, one a lane, built in registers: a 4x4 transpose in each
 * half of the 8-wide rows. (Scalar stores into rows in memory and a vector load of each row
 * stall: store-to-load forwarding cannot merge eight stores; 5-7% of a render.) */
inline void rows_of_lanes(float3 a0, float3 a1, float3 a2, float3 a3, float3 a4, float3 a5,
                          float3 a6, float3 a7, floatb* x, floatb* y, floatb* z) {
    /* as_float4: a float3 is stored as 4 floats; the 4th is never read back */
    floatb v0 = (floatb)(as_float4(a0), as_float4(a4)), v1 = (floatb)(as_float4(a1), as_float4(a5));
    floatb v2 = (floatb)(as_float4(a2), as_float4(a6)), v3 = (floatb)(as_float4(a3), as_float4(a7));
    const uint8 lo = (uint8)(0, 8, 1, 9, 4, 12, 5, 13), hi = (uint8)(2, 10, 3, 11, 6, 14, 7, 15);
    floatb t0 = shuffle2(v0, v1, lo), t1 = shuffle2(v0, v1, hi); /* x0 x1 y0 y1 | x4 x5 y4 y5 */
    floatb t2 = shuffle2(v2, v3, lo), t3 = shuffle2(v2, v3, hi);
    const uint8 even = (uint8)(0, 1, 8, 9, 4, 5, 12, 13), odd = (uint8)(2, 3, 10, 11, 6, 7, 14, 15);
    *x = shuffle2(t0, t2, even);
    *y = shuffle2(t0, t2, odd);
    *z = shuffle2(t1, t3, even);
}

/* The packet of eight rays, one a lane. */
inline RayPacket ray_packet(Ray r0, Ray r1, Ray r2, Ray r3, Ray r4, Ray r5, Ray r6, Ray r7) {
    RayPacket p;
    rows_of_lanes(r0.origin, r1.origin, r2.origin, r3.origin, r4.origin, r5.origin, r6.origin,
                  r7.origin, &p.ox, &p.oy, &p.oz);
    rows_of_lanes(r0.dir, r1.dir, r2.dir, r3.dir, r4.dir, r5.dir, r6.dir, r7.dir, &p.dx, &p.dy,
                  &p.dz);
    return p;
}

/* a[0] f, ..., a[7] f: the arguments of ray_packet from an array (f: a member, or nothing) */
#define LANES_OF(a, f) a[0] f, a[1] f, a[2] f, a[3] f, a[4] f, a[5] f, a[6] f, a[7] f

/* Nearest root in (0, tmax) of every lane's ray with a sphere (INF where none); the same
 * arithmetic as kernels/geometry.cl intersect_sphere, lane-wise. */
inline floatb sphere_packet(float3 center, float radius, const RayPacket* r, floatb tmax) {
    floatb fx = r->ox - center.x, fy = r->oy - center.y, fz = r->oz - center.z;
    floatb b = fx * r->dx + fy * r->dy + fz * r->dz;
    floatb px = fx - b * r->dx, py = fy - b * r->dy, pz = fz - b * r->dz;
    floatb disc = radius * radius - (px * px + py * py + pz * pz);
    floatb root = sqrt(fmax(disc, 0.0f));
    floatb c = (fx * fx + fy * fy + fz * fz) - radius * radius;
    floatb q = select(-b + root, -b - root, b > 0.0f);
    floatb t0 = select((floatb)(0.0f), c / q, q != 0.0f);
    intb swap = t0 > q;
    floatb near = select(t0, q, swap), far = select(q, t0, swap);
    floatb t = select((floatb)(INF_F), far, (far > 0.0f) & (far < tmax));
    t = select(t, near, (near > 0.0f) & (near < tmax));
    return select((floatb)(INF_F), t, disc >= 0.0f);
}

/* Plane hit in (0, tmax) of every lane's ray with a quad or disk, and its (u, v); INF where
 * none. The arithmetic of kernels/geometry.cl intersect_planar, lane-wise. */
inline floatb planar_packet(__global const Shape* s, const RayPacket* r, floatb tmax, floatb* u,
                            floatb* v) {
    float3 n = V3(s->normal), c = V3(s->center), du = V3(s->dual_u), dv = V3(s->dual_v);
    floatb denom = n.x * r->dx + n.y * r->dy + n.z * r->dz;
    floatb t = ((c.x - r->ox) * n.x + (c.y - r->oy) * n.y + (c.z - r->oz) * n.z) / denom;
    floatb rx = r->ox + t * r->dx - c.x, ry = r->oy + t * r->dy - c.y;
    floatb rz = r->oz + t * r->dz - c.z;
    *u = rx * du.x + ry * du.y + rz * du.z;
    *v = rx * dv.x + ry * dv.y + rz * dv.z;
    intb inside = s->type == SHAPE_QUAD ? (fabs(*u) <= 0.5f) & (fabs(*v) <= 0.5f)
                                        : (*u * *u + *v * *v <= 1.0f);
    intb ok = (denom != 0.0f) & (t > 0.0f) & (t < tmax) & inside;
    return select((floatb)(INF_F), t, ok);
}

/* Closest hit of every lane within (0, tmax) (tmax < 0 for lanes without a ray): t, shape and
 * (u, v) per lane, t = INF and shape -1 on a miss. Any hit instead, when any_hit is set:
 * then only whether each lane is occluded counts, and the loop stops once all are. */
inline intb intersect_packet(const SceneData* scene, const RayPacket* r, floatb tmax, bool any_hit,
                             floatb* t_out, floatb* u_out, floatb* v_out) {
    floatb best = tmax;
    floatb best_u = (floatb)(0.0f), best_v = (floatb)(0.0f);
    intb shape = (intb)(-1);
    intb wanted = tmax > 0.0f;
    for (int i = 0; i < scene->shape_count; ++i) {
        __global const Shape* s = &scene->shapes[i];
        floatb t, u = (floatb)(0.0f), v = (floatb)(0.0f);
#ifdef HAS_SPHERE
        if (s->type == SHAPE_SPHERE) {
            t = sphere_packet(V3(s->center), s->radius, r, best);
        } else
#endif
        {
#if defined(HAS_QUAD) || defined(HAS_DISK)
            t = planar_packet(s, r, best, &u, &v);
#else
            t = (floatb)(INF_F);
#endif
        }
        intb closer = t < best;
        best = select(best, t, closer);
        best_u = select(best_u, u, closer);
        best_v = select(best_v, v, closer);
        shape = select(shape, (intb)(i), closer);
        if (any_hit && !any(wanted & (shape < 0))) break;
    }
    *t_out = best;
    *u_out = best_u;
    *v_out = best_v;
    return shape;
}

/* The closest hits of one packet (as intersect_packet) and the occlusion of a second (the
 * shadow rays), in one pass over the shapes: each shape's data is loaded once for both. */
inline intb intersect_occlude_packet(const SceneData* scene, const RayPacket* r, floatb tmax,
                                     const RayPacket* sr, floatb shadow_tmax, floatb* t_out,
                                     intb* occluded) {
    floatb best = tmax;
    intb shape = (intb)(-1);
    intb blocked = (intb)(0);
    for (int i = 0; i < scene->shape_count; ++i) {
        __global const Shape* s = &scene->shapes[i];
        floatb t, ts;
#ifdef HAS_SPHERE
        if (s->type == SHAPE_SPHERE) {
            float3 c = V3(s->center);
            t = sphere_packet(c, s->radius, r, best);
            ts = sphere_packet(c, s->radius, sr, shadow_tmax);
        } else
#endif
        {
#if defined(HAS_QUAD) || defined(HAS_DISK)
            floatb u, v;
            t = planar_packet(s, r, best, &u, &v);
            ts = planar_packet(s, sr, shadow_tmax, &u, &v);
#else
            t = ts = (floatb)(INF_F);
#endif
        }
        intb closer = t < best;
        best = select(best, t, closer);
        shape = select(shape, (intb)(i), closer);
        blocked |= ts < shadow_tmax;
    }
    *t_out = best;
    *occluded = blocked;
    return shape;
}

#ifdef TEST_KERNELS /* tests/test_packet.py: trace_rays of kernels/bvh.cl, PACKET_LANES rays an item */
__kernel void trace_rays_packet(SCENE_ARGS, __global const float* origins,
                                __global const float* dirs, int count, int any_hit,
                                __global float* t_out, __global int* prim_out,
                                __global float2* uv_out) {
    int first = get_global_id(0) * PACKET_LANES;
    if (first >= count) return;
    SCENE_INIT;
    Ray lane_ray[PACKET_LANES];
    float tmax[PACKET_LANES];
    for (int k = 0; k < PACKET_LANES; ++k) {
        bool live = first + k < count;
        lane_ray[k] = live ? (Ray){vload3(first + k, origins), vload3(first + k, dirs)} : NO_RAY;
        tmax[k] = live ? INF_F : -1.0f;
    }
    RayPacket rays = ray_packet(LANES_OF(lane_ray, ));
    floatb t, u, v;
    intb shape = intersect_packet(&scene, &rays, vloadb(0, tmax), any_hit != 0, &t, &u, &v);
    float t_lane[PACKET_LANES], u_lane[PACKET_LANES], v_lane[PACKET_LANES];
    int shape_lane[PACKET_LANES];
    packet_store_hits(t, u, v, shape, t_lane, u_lane, v_lane, shape_lane);
    for (int k = 0; k < PACKET_LANES && first + k < count; ++k) {
        bool hit = shape_lane[k] >= 0;
        t_out[first + k] = hit ? t_lane[k] : INF_F;
        prim_out[first + k] = shape_lane[k];
        uv_out[first + k] = hit ? (float2)(u_lane[k], v_lane[k]) : (float2)(0.0f, 0.0f);
    }
}

/* For tests: intersect_occlude_packet on rays [8i, 8i + 8) (closest hit, tmax INF; tmax < 0
 * for a lane leaves it out, as render_pass does for dead paths) together with shadow rays
 * (occluded within their shadow_tmax, < 0 for none): t and shape as trace_rays_packet,
 * occluded 0 or 1. */
__kernel void trace_occlude_packet(SCENE_ARGS, __global const float* origins,
                                   __global const float* dirs, __global const float* tmax_in,
                                   __global const float* shadow_origins,
                                   __global const float* shadow_dirs,
                                   __global const float* shadow_tmax_in, int count,
                                   __global float* t_out, __global int* prim_out,
                                   __global int* occluded_out) {
    int first = get_global_id(0) * PACKET_LANES;
    if (first >= count) return;
    SCENE_INIT;
    Ray lane_ray[PACKET_LANES], lane_shadow_ray[PACKET_LANES];
    float tmax[PACKET_LANES], shadow_tmax[PACKET_LANES];
    for (int k = 0; k < PACKET_LANES; ++k) {
        bool live = first + k < count;
        int i = live ? first + k : 0;
        lane_ray[k] = live ? (Ray){vload3(i, origins), vload3(i, dirs)} : NO_RAY;
        tmax[k] = live ? tmax_in[i] : -1.0f;
        lane_shadow_ray[k] = live ? (Ray){vload3(i, shadow_origins), vload3(i, shadow_dirs)} : NO_RAY;
        shadow_tmax[k] = live ? shadow_tmax_in[i] : -1.0f;
    }
    RayPacket rays = ray_packet(LANES_OF(lane_ray, ));
    RayPacket shadow_rays = ray_packet(LANES_OF(lane_shadow_ray, ));
    floatb t;
    intb occluded;
    intb shape = intersect_occlude_packet(&scene, &rays, vloadb(0, tmax), &shadow_rays,
                                          vloadb(0, shadow_tmax), &t, &occluded);
    float t_lane[PACKET_LANES];
    int shape_lane[PACKET_LANES], occluded_lane[PACKET_LANES];
    vstoreb(t, 0, t_lane);
    vstoreb(shape, 0, shape_lane);
    vstoreb(occluded, 0, occluded_lane);
    for (int k = 0; k < PACKET_LANES && first + k < count; ++k) {
        t_out[first + k] = shape_lane[k] >= 0 ? t_lane[k] : INF_F;
        prim_out[first + k] = shape_lane[k];
        occluded_out[first + k] = occluded_lane[k] != 0;
    }
}
#endif

#endif /* PACKET_PATHS */
