/* darts' phong and blinn-phong lobes, normalized so that a sample's weight is the color.
 * phong: f cos = color (n + 1) / (2 pi) max(0, dot(wi, r))^n around the mirror direction r.
 * blinn-phong: the half vector h follows (n + 1) / (2 pi) cos^n(theta_h) about the normal and
 * f cos = color * pdf(wi), pdf(wi) = pdf(h) / (4 dot(wo, h)). Samples below the surface are
 * rejected. */

#ifdef HAS_MAT_PHONG
inline bool phong_sample(MaterialRef m, float3 wo, float4 u, BsdfSample* s) {
    if (wo.z <= 0.0f) return false;
    float3 r = (float3)(-wo.x, -wo.y, wo.z);
    Frame f = frame_from_normal(r);
    s->wi = to_world(f, sample_cosine_power(u.xy, m->exponent));
    if (s->wi.z <= 0.0f) return false;
    s->pdf = cosine_power_pdf(dot(s->wi, r), m->exponent);
    s->weight = V3(m->color);
    s->delta = 0;
    return s->pdf > 0.0f;
}

inline float phong_pdf(MaterialRef m, float3 wo, float3 wi) {
    if (wo.z <= 0.0f || wi.z <= 0.0f) return 0.0f;
    float3 r = (float3)(-wo.x, -wo.y, wo.z);
    return cosine_power_pdf(dot(wi, r), m->exponent);
}

inline float3 phong_eval(MaterialRef m, float3 wo, float3 wi) {
    return V3(m->color) * phong_pdf(m, wo, wi);
}
#endif

#ifdef HAS_MAT_BLINN_PHONG
inline bool blinn_phong_sample(MaterialRef m, float3 wo, float4 u, BsdfSample* s) {
    if (wo.z <= 0.0f) return false;
    float3 h = sample_cosine_power(u.xy, m->exponent);
    float wo_h = dot(wo, h);
    if (wo_h <= 0.0f) return false;
    s->wi = 2.0f * wo_h * h - wo;
    if (s->wi.z <= 0.0f) return false;
    s->pdf = cosine_power_pdf(h.z, m->exponent) / (4.0f * wo_h);
    s->weight = V3(m->color);
    s->delta = 0;
    return s->pdf > 0.0f;
}

inline float blinn_phong_pdf(MaterialRef m, float3 wo, float3 wi) {
    if (wo.z <= 0.0f || wi.z <= 0.0f) return 0.0f;
    float3 h = normalize(wo + wi);
    float wo_h = dot(wo, h);
    if (wo_h <= 0.0f) return 0.0f;
    return cosine_power_pdf(h.z, m->exponent) / (4.0f * wo_h);
}

inline float3 blinn_phong_eval(MaterialRef m, float3 wo, float3 wi) {
    return V3(m->color) * blinn_phong_pdf(m, wo, wi);
}
#endif
