/* Lambertian reflection: f = albedo / pi, sampled with the cosine-weighted hemisphere. */

inline bool diffuse_sample(__global const Material* m, float3 wo, float4 u, BsdfSample* s) {
    if (wo.z <= 0.0f) return false;
    s->wi = sample_cosine_hemisphere(u.xy);
    s->pdf = cosine_hemisphere_pdf(s->wi.z);
    s->weight = V3(m->color);
    s->delta = 0;
    return s->pdf > 0.0f;
}

inline float3 diffuse_eval(__global const Material* m, float3 wo, float3 wi) {
    if (wo.z <= 0.0f || wi.z <= 0.0f) return (float3)(0.0f);
    return V3(m->color) * (wi.z * INV_PI);
}

inline float diffuse_pdf(__global const Material* m, float3 wo, float3 wi) {
    return wo.z > 0.0f ? cosine_hemisphere_pdf(wi.z) : 0.0f;
}
