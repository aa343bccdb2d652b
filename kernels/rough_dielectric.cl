/* Rough dielectric: microfacet reflection and refraction (Walter et al. 2007) with the GGX or
 * Beckmann distribution, the height-correlated Smith term and visible-normal sampling of
 * kernels/microfacet.h. Tints: color = reflectance, color2 = transmittance.
 *
 * It refracts from both sides. For wo.z < 0 (wo inside) the frame is mirrored, z -> -z, so
 * that wo is on top; the microsurface seen from below has the same slope statistics (D is
 * even in h_xy), and only the relative index changes: eta = n_t / n_o (the index on wi's
 * side over the one on wo's side) is ior from outside and 1 / ior from inside. In that
 * frame, with L(w) = |w_z| (1 + 2 Lambda(w)) of kernels/microfacet.h:
 *
 * reflection (wi_z > 0): h = (wo + wi) / |wo + wi|, F = F(wo.h),
 *     f cos = F D G2 / (4 wo_z)       = F D wi_z / (2 (L(wo) wi_z + L(wi) wo_z)),
 *     pdf   = F D_wo(h) / (4 wo.h)    = F D / (2 (wo_z + L(wo))),
 * refraction (wi_z < 0): h = +-(wo + eta wi) / |wo + eta wi|, the sign that puts h on top
 *     (Walter's generalized half vector); a facet refracts only where wo.h > 0 > wi.h;
 *     F = F(wo.h) from wo's side; with wo.h + eta wi.h = |wo + eta wi| (h is along it),
 *     f cos = (1 - F) D G2 wo.h |wi.h| / (wo_z |wo + eta wi|^2)
 *           = 2 (1 - F) D |wi_z| wo.h |wi.h| / ((L(wo) |wi_z| + L(wi) wo_z) |wo + eta wi|^2),
 *     pdf   = (1 - F) D_wo(h) |dh / dwi| = (1 - F) D_wo(h) eta^2 |wi.h| / |wo + eta wi|^2
 *           = 2 (1 - F) D wo.h eta^2 |wi.h| / ((wo_z + L(wo)) |wo + eta wi|^2),
 * where D_wo(h) = G1(wo) D(h) wo.h / wo_z is the density of visible normals. This f is the
 * BTDF for radiance: Walter's BTDF times (n_o / n_t)^2 = 1 / eta^2, the radiance scale on
 * refraction that the smooth dielectric applies (kernels/dielectric.cl), so that
 * f(wo, wi) / n_o^2 = f(wi, wo) / n_i^2 (n_o, n_i the indices on wo's and wi's side).
 *
 * Sampling draws h from D_wo (kernels/microfacet.h), reflects with probability F(wo.h) (total
 * internal reflection: F = 1), else refracts about h; the pdf is that of the sampled lobe times
 * its probability, so F cancels from the weights:
 *     reflection  color  G2 / G1          = color  wi_z (wo_z + L(wo)) / (L(wo) wi_z + L(wi) wo_z),
 *     refraction  color2 G2 / G1 / eta^2  (the same with |wi_z|),
 * at most the tint (times 1 / eta^2 on refraction). A reflected wi below the surface or a
 * refracted one above it is absorbed (the single-scattering microfacet model's energy loss). */

/* The mirrored frame's relative index eta = n_t / n_o and the flip of z (+1 or -1). */
#ifdef HAS_MAT_ROUGH_DIELECTRIC
inline float rough_dielectric_eta(MaterialRef m, float wo_z, float* flip) {
    *flip = wo_z >= 0.0f ? 1.0f : -1.0f;
    return wo_z >= 0.0f ? m->ior : 1.0f / m->ior;
}

/* f cos and the pdf of the pair (wo, wi) in the mirrored frame (wo.z > 0), given
 * lo = L(wo) and li = L(wi). */
inline float3 rough_dielectric_eval_pdf_l(MaterialRef m, float eta, float3 wo, float3 wi,
                                          float lo, float li, float* pdf) {
    *pdf = 0.0f;
    if (!(wo.z > 0.0f) || wi.z == 0.0f) return (float3)(0.0f);
    float2 alpha = microfacet_alphas(m);
    int dist = m->distribution;
    float cos_t;
    if (wi.z > 0.0f) {
        float3 h = normalize(wo + wi);
        float f = fresnel_dielectric(dot(wo, h), 1.0f / eta, &cos_t);
        float d = microfacet_d(h, alpha, dist);
        *pdf = f * d / (2.0f * (wo.z + lo));
        return V3(m->color) * (f * d * wi.z / fmax(2.0f * (lo * wi.z + li * wo.z), 1e-30f));
    }
    float3 v = wo + eta * wi;
    float len2 = dot(v, v);
    if (!(len2 > 1e-30f)) return (float3)(0.0f);
    float3 h = v * rsqrt(len2);
    if (h.z < 0.0f) h = -h;
    float wo_h = dot(wo, h), wi_h = dot(wi, h);
    if (!(wo_h > 0.0f && wi_h < 0.0f)) return (float3)(0.0f); /* not a refraction by h */
    float t = 1.0f - fresnel_dielectric(wo_h, 1.0f / eta, &cos_t);
    float d = microfacet_d(h, alpha, dist);
    float a_wi_z = -wi.z, a_wi_h = -wi_h;
    float common = 2.0f * t * d * wo_h * a_wi_h / len2;
    *pdf = common * eta * eta / (wo.z + lo);
    return V3(m->color2) * (common * a_wi_z / fmax(lo * a_wi_z + li * wo.z, 1e-30f));
}

/* f cos and the pdf of the pair (wo, wi) in the mirrored frame (wo.z > 0). */
inline float3 rough_dielectric_eval_pdf(MaterialRef m, float eta, float3 wo,
                                        float3 wi, float* pdf) {
    float2 alpha = microfacet_alphas(m);
    int dist = m->distribution;
    float lo = microfacet_projected_roughness(wo, alpha, dist);
    float li = microfacet_projected_roughness(wi, alpha, dist);
    return rough_dielectric_eval_pdf_l(m, eta, wo, wi, lo, li, pdf);
}

inline bool rough_dielectric_sample(MaterialRef m, float3 wo_in, float4 u,
                                    BsdfSample* s) {
    float flip;
    float eta = rough_dielectric_eta(m, wo_in.z, &flip);
    float3 wo = (float3)(wo_in.x, wo_in.y, flip * wo_in.z);
    if (!(wo.z > 0.0f)) return false;
    float2 alpha = microfacet_alphas(m);
    int dist = m->distribution;
    float lo; /* L(wo), from the sampler */
    float3 h = microfacet_sample_visible_normal(wo, alpha, u.xy, dist, &lo);
    float wo_h = dot(wo, h);
    if (wo_h <= 0.0f) return false;
    float cos_t;
    float f = fresnel_dielectric(wo_h, 1.0f / eta, &cos_t);
    bool reflect = u.z < f;
    float3 wi;
    if (reflect) {
        wi = 2.0f * wo_h * h - wo;
        if (wi.z <= 0.0f) return false; /* reflected below the surface: absorbed */
    } else {
        /* Snell's law about h with n_o / n_t = 1 / eta; wi.h = -cos_t */
        float inv_eta = 1.0f / eta;
        wi = normalize((inv_eta * wo_h - cos_t) * h - inv_eta * wo);
        if (wi.z >= 0.0f) return false; /* refracted back to wo's side: absorbed */
    }
    float li = microfacet_projected_roughness(wi, alpha, dist);
    float a_wi_z = fabs(wi.z);
    float g_ratio = a_wi_z * (wo.z + lo) / fmax(lo * a_wi_z + li * wo.z, 1e-30f); /* G2 / G1 */
    /* the pdf from (wo, wi), as rough_dielectric_pdf computes it (lo and li are the values
     * it computes): MIS sees one value for a direction whichever strategy produced it */
    float pdf;
    rough_dielectric_eval_pdf_l(m, eta, wo, wi, lo, li, &pdf);
    s->wi = (float3)(wi.x, wi.y, flip * wi.z);
    s->weight = reflect ? V3(m->color) * g_ratio : V3(m->color2) * (g_ratio / (eta * eta));
    s->pdf = pdf;
    s->delta = 0;
    return pdf > 0.0f;
}

inline float3 rough_dielectric_eval(MaterialRef m, float3 wo, float3 wi) {
    float flip, pdf;
    float eta = rough_dielectric_eta(m, wo.z, &flip);
    return rough_dielectric_eval_pdf(m, eta, (float3)(wo.x, wo.y, flip * wo.z),
                                     (float3)(wi.x, wi.y, flip * wi.z), &pdf);
}

inline float rough_dielectric_pdf(MaterialRef m, float3 wo, float3 wi) {
    float flip, pdf;
    float eta = rough_dielectric_eta(m, wo.z, &flip);
    rough_dielectric_eval_pdf(m, eta, (float3)(wo.x, wo.y, flip * wo.z),
                              (float3)(wi.x, wi.y, flip * wi.z), &pdf);
    return pdf;
}
#endif
