/* darts' utility integrators, one camera ray per sample (the one-ray path of
 * kernels/accumulate.cl):
 *   INTEGRATOR_AO       ambient occlusion: from the first hit, a direction drawn from the
 *                       cosine-weighted hemisphere about the shading normal (turned to the
 *                       viewer) and one unbounded visibility ray; 1 where it escapes, else 0.
 *                       The mean is (1/pi) * the integral of V cos over the hemisphere: 1 on an
 *                       open plane, 1 - (r/d)^2 cos(theta) beside a sphere of radius r at
 *                       distance d that is wholly above the horizon.
 *   INTEGRATOR_NORMALS  |shading normal| of the first hit, component-wise (darts' normals).
 * Both return 0 where the camera ray escapes, and record no AOVs. */

#if defined(INTEGRATOR_AO) || defined(INTEGRATOR_NORMALS)
inline float3 trace_utility(const SceneData* scene, Ray ray, Rng* rng) {
    Hit hit;
    if (!intersect_scene(scene, ray, INF_F, false, &hit)) return (float3)(0.0f);
    Surface sf = surface_at(scene, ray, hit);
#ifdef INTEGRATOR_NORMALS
    return fabs(sf.ns);
#else
    float3 wo_world = -ray.dir;
    float side = dot(sf.ng, wo_world) >= 0.0f ? 1.0f : -1.0f;
    float3 ns = side * sf.ns, ng = side * sf.ng;
    float3 wi = to_world(frame_from_normal(ns), sample_cosine_hemisphere(rng_next4(rng).xy));
    if (dot(wi, ng) <= 0.0f) return (float3)(0.0f); /* below the surface itself */
    Ray occlusion;
    occlusion.origin = offset_origin(sf.p, ng, wi);
    occlusion.dir = wi;
    return visible(scene, occlusion, INF_F) ? (float3)(1.0f) : (float3)(0.0f);
#endif
}
#endif
