/* Conductors (metals): a complex index of refraction eta + i k per RGB channel, relative to the
 * outside medium, and a tint (color) that multiplies the Fresnel reflectance.
 *   conductor        a smooth mirror: weight = tint * F(cos theta_o), a delta lobe.
 *   rough conductor  GGX or Beckmann microfacets (Walter et al. 2007; Material.distribution),
 *                    anisotropic alpha_u along the tangent and alpha_v along the bitangent,
 *                    the height-correlated Smith masking-shadowing term (Heitz 2014), and
 *                    sampling of the distribution of visible normals (kernels/microfacet.h),
 *                    so a sample's weight F G2 / G1 never exceeds F, even at grazing angles.
 *
 * Every Smith term is written with the projected roughness s(w) = L(w) = w_z (1 + 2 Lambda(w))
 * of kernels/microfacet.h (GGX: sqrt(w_z^2 + alpha_u^2 w_x^2 + alpha_v^2 w_y^2)), so
 *     G1(wo)     = 2 wo_z / (wo_z + s(wo)),
 *     G2(wo, wi) = 1 / (1 + Lambda(wo) + Lambda(wi)) = 2 wo_z wi_z / (s(wo) wi_z + s(wi) wo_z),
 *     f cos      = F D G2 / (4 wo_z)                  = F D wi_z / (2 (s(wo) wi_z + s(wi) wo_z)),
 *     pdf(wi)    = G1(wo) D (wo.h) / wo_z / (4 wo.h)  = D / (2 (wo_z + s(wo))),
 *     weight     = f cos / pdf = F wi_z (wo_z + s(wo)) / (s(wo) wi_z + s(wi) wo_z),
 * none of which divides by a cosine, so cos theta -> 0 stays finite. */

/* Unpolarized Fresnel reflectance of a conductor per channel, exact for complex eta + i k
 * (the closed form of the complex Fresnel equations, as in pbrt's FrConductor). The real part
 * a^2 of the complex cosine is taken from whichever form does not cancel: for metals
 * t0 = eta^2 - k^2 - sin^2 is large and negative, and (a2b2 + t0) / 2 would lose digits. */
inline float3 fresnel_conductor(float cos_i, float3 eta, float3 k) {
    float c = clamp(cos_i, 0.0f, 1.0f);
    float c2 = c * c;
    float s2 = 1.0f - c2;
    float3 eta2 = eta * eta, k2 = k * k;
    float3 t0 = (eta2 - k2 - 1.0f) + c2; /* eta^2 - k^2 - sin^2, exact for eta = 1 at grazing */
    float3 a2b2 = sqrt(t0 * t0 + 4.0f * eta2 * k2); /* |n^2 - sin^2| */
    float3 a2_plus = 0.5f * (a2b2 + t0);
    float3 a2_minus = 2.0f * eta2 * k2 / fmax(a2b2 - t0, 1e-30f);
    float3 a2 = t0 >= 0.0f ? a2_plus : a2_minus;
    float3 a = sqrt(fmax(a2, 0.0f));
    float3 t1 = a2b2 + c2;
    float3 t2 = 2.0f * c * a;
    float3 rs = (t1 - t2) / fmax(t1 + t2, 1e-30f);
    float3 t3 = c2 * a2b2 + s2 * s2;
    float3 t4 = t2 * s2;
    float3 rp = rs * (t3 - t4) / fmax(t3 + t4, 1e-30f);
    return clamp(0.5f * (rs + rp), 0.0f, 1.0f);
}

inline float3 conductor_reflectance(MaterialRef m, float cos_i) {
    return V3(m->color) * fresnel_conductor(cos_i, V3(m->eta), V3(m->k));
}

#ifdef HAS_MAT_CONDUCTOR
inline bool conductor_sample(MaterialRef m, float3 wo, float4 u, BsdfSample* s) {
    if (wo.z <= 0.0f) return false;
    s->wi = (float3)(-wo.x, -wo.y, wo.z);
    s->weight = conductor_reflectance(m, wo.z);
    s->pdf = 0.0f;
    s->delta = 1;
    return true;
}
#endif

/* ---- rough ---- */

#ifdef HAS_MAT_ROUGH_CONDUCTOR
inline bool rough_conductor_sample(MaterialRef m, float3 wo, float4 u, BsdfSample* s) {
    if (wo.z <= 0.0f) return false;
    float2 alpha = microfacet_alphas(m);
    int dist = m->distribution;
    float so; /* L(wo), from the sampler */
    float3 h = microfacet_sample_visible_normal(wo, alpha, u.xy, dist, &so);
    float wo_h = dot(wo, h);
    if (wo_h <= 0.0f) return false;
    float3 wi = 2.0f * wo_h * h - wo;
    if (wi.z <= 0.0f) return false; /* reflected below the horizon: the path is absorbed */
    float si = microfacet_projected_roughness(wi, alpha, dist);
    s->wi = wi;
    /* the pdf from wo + wi, exactly as rough_conductor_pdf computes it, so MIS sees one value
     * for a direction whichever strategy produced it (at grazing angles and tiny alphas the
     * float32 round trip h -> wi -> h moves D by a few percent) */
    s->pdf = microfacet_d(normalize(wo + wi), alpha, dist) / (2.0f * (wo.z + so));
    s->weight = conductor_reflectance(m, wo_h) * (wi.z * (wo.z + so) / fmax(so * wi.z + si * wo.z, 1e-30f));
    s->delta = 0;
    return s->pdf > 0.0f;
}

inline float3 rough_conductor_eval(MaterialRef m, float3 wo, float3 wi) {
    if (wo.z <= 0.0f || wi.z <= 0.0f) return (float3)(0.0f);
    float2 alpha = microfacet_alphas(m);
    int dist = m->distribution;
    float3 h = normalize(wo + wi);
    float so = microfacet_projected_roughness(wo, alpha, dist);
    float si = microfacet_projected_roughness(wi, alpha, dist);
    float g2_term = wi.z / fmax(2.0f * (so * wi.z + si * wo.z), 1e-30f);
    return conductor_reflectance(m, dot(wo, h)) * (microfacet_d(h, alpha, dist) * g2_term);
}

inline float rough_conductor_pdf(MaterialRef m, float3 wo, float3 wi) {
    if (wo.z <= 0.0f || wi.z <= 0.0f) return 0.0f;
    float2 alpha = microfacet_alphas(m);
    int dist = m->distribution;
    float3 h = normalize(wo + wi);
    float so = microfacet_projected_roughness(wo, alpha, dist);
    return microfacet_d(h, alpha, dist) / (2.0f * (wo.z + so));
}
#endif
