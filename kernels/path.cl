/* Unidirectional path tracing, darts' three flavours selected at build time:
 *   INTEGRATOR_MATS  BSDF sampling only (emission counted where paths hit it),
 *   INTEGRATOR_NEE   light sampling at every non-specular vertex,
 *   INTEGRATOR_MIS   both, weighted by the power (or balance) heuristic.
 * Delta lights can only be reached by light sampling, so every flavour samples them.
 * MAX_BOUNCES scattering events at most; Russian roulette from RR_START_DEPTH when enabled. */

#ifndef RR_START_DEPTH
#define RR_START_DEPTH 3
#endif

typedef struct PathAovs {
    float3 albedo;
    float3 normal;
} PathAovs;

inline float3 trace_path(const SceneData* scene, Ray ray, Rng* rng, PathAovs* aovs) {
    float3 radiance = (float3)(0.0f);
    float3 throughput = (float3)(1.0f);
    bool specular_bounce = true; /* camera rays count emission fully */
    float bsdf_pdf_prev = 0.0f;
    float3 prev_p = ray.origin;
    aovs->albedo = (float3)(0.0f);
    aovs->normal = (float3)(0.0f);

    for (int depth = 0;; ++depth) {
        Hit hit;
        if (!intersect_scene(scene, ray, INF_F, false, &hit)) {
            radiance += throughput * scene->background;
#ifdef HAS_LIGHT_SUN
            radiance += throughput * sun_radiance(scene, ray.dir, specular_bounce, bsdf_pdf_prev);
#endif
            break;
        }
        Surface sf = surface_at(scene, ray, hit);
        __global const Material* mat = &scene->materials[sf.material];
        float3 wo_world = -ray.dir;

        if (depth == 0) {
            aovs->albedo = V3(mat->color);
            aovs->normal = dot(sf.ns, wo_world) >= 0.0f ? sf.ns : -sf.ns;
        }

        /* Emission from the front side of an area light. */
        if (sf.light >= 0 && dot(sf.ng, wo_world) > 0.0f) {
            __global const Light* l = &scene->lights[sf.light];
            float3 center = sf.p;
            if (hit.primitive < scene->shape_count) center = V3(scene->shapes[hit.primitive].center);
            float3 le = V3(l->radiance) * emission_scale(l, center, prev_p);
#if defined(INTEGRATOR_MATS)
            float w = 1.0f;
#elif defined(INTEGRATOR_NEE)
            float w = specular_bounce ? 1.0f : 0.0f;
#else
            float w = 1.0f;
            if (!specular_bounce) {
                float light_pdf = l->pmf * primitive_light_pdf(scene, l, prev_p, sf.p, sf.ng);
                w = mis_weight(bsdf_pdf_prev, light_pdf);
            }
#endif
            radiance += throughput * le * w;
        }
        if (mat->type == MAT_EMISSION || depth >= MAX_BOUNCES) break;

        /* Shading frame; opaque materials are two-sided, so face it towards the viewer. */
        float3 ns = sf.ns, ng = sf.ng;
        if (material_is_two_sided(mat) && dot(ng, wo_world) < 0.0f) {
            ns = -ns;
            ng = -ng;
        }
#ifdef HAS_ANISOTROPY
        Frame frame = mat->alpha_u != mat->alpha_v ? frame_from_normal_tangent(ns, sf.dpdu)
                                                   : frame_from_normal(ns);
#else
        Frame frame = frame_from_normal(ns);
#endif
        float3 wo = to_local(frame, wo_world);
        bool delta_material = material_is_delta(mat);

        /* Next-event estimation. */
        float4 u_light = rng_next4(rng);
        if (!delta_material) {
            LightSample ls;
            /* Sample from the shadow ray's origin: sampled from sf.p but tested from the offset
             * point, rays near a sphere light's silhouette hit the sphere early (0.1-0.5% dark). */
            float3 p_front = offset_origin(sf.p, ng, ng);
            if (sample_light(scene, p_front, u_light, &ls)) {
#if defined(INTEGRATOR_MATS)
                bool use = ls.delta;
#else
                bool use = true;
#endif
                float3 wi = to_local(frame, ls.wi);
                /* a direction must be on the same side of the geometric and shading normals */
                bool consistent = dot(ls.wi, ng) * wi.z > 0.0f;
                if (use && consistent) {
                    float3 f = bsdf_eval(mat, wo, wi);
                    if (!is_black(f)) {
                        float3 o = dot(ls.wi, ng) >= 0.0f ? p_front : offset_origin(sf.p, ng, ls.wi);
                        Ray shadow = {o, ls.wi};
                        float max_t = isinf(ls.dist) ? INF_F : ls.dist * (1.0f - 1e-4f);
                        if (visible(scene, shadow, max_t)) {
#if defined(INTEGRATOR_MIS)
                            float w = ls.delta ? 1.0f : mis_weight(ls.pdf, bsdf_pdf(mat, wo, wi));
#else
                            float w = 1.0f;
#endif
                            radiance += throughput * f * ls.li * (w / ls.pdf);
                        }
                    }
                }
            }
        }

        /* Continue the path by sampling the BSDF. */
        BsdfSample bs;
        float4 u_bsdf = rng_next4(rng);
        if (!bsdf_sample(mat, wo, u_bsdf, &bs)) break;
        float3 wi_world = to_world(frame, bs.wi);
        if (dot(wi_world, ng) * bs.wi.z <= 0.0f && !(mat->type == MAT_DIELECTRIC)) break;
        throughput *= bs.weight;
        specular_bounce = bs.delta != 0;
        bsdf_pdf_prev = bs.pdf;
        prev_p = sf.p;

#ifdef RUSSIAN_ROULETTE
        if (depth + 1 >= RR_START_DEPTH) {
            float q = fmin(max_component(throughput), 0.95f);
            if (u_bsdf.w >= q) break;
            throughput /= q;
        }
#endif
        if (is_black(throughput)) break;
        ray.origin = offset_origin(sf.p, sf.ng, wi_world);
        ray.dir = wi_world;
    }
    return radiance;
}
