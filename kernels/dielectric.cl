/* Smooth dielectric (glass): Fresnel-weighted choice between mirror reflection and refraction.
 * Radiance is scaled by (n_i / n_t)^2 on refraction (non-symmetric transport, as in pbrt and
 * Mitsuba). Tints: color = reflectance, color2 = transmittance. */

#ifdef HAS_MAT_DIELECTRIC
inline bool dielectric_sample(MaterialRef m, float3 wo, float4 u, BsdfSample* s) {
    bool entering = wo.z > 0.0f;
    float eta = entering ? 1.0f / m->ior : m->ior; /* n_incident / n_transmitted */
    float cos_i = fabs(wo.z);
    float cos_t;
    float f = fresnel_dielectric(cos_i, eta, &cos_t);
    s->delta = 1;
    s->pdf = 0.0f;
    if (u.x < f) {
        s->wi = (float3)(-wo.x, -wo.y, wo.z);
        s->weight = V3(m->color);
    } else {
        float sign = entering ? -1.0f : 1.0f;
        s->wi = normalize((float3)(-eta * wo.x, -eta * wo.y, sign * cos_t));
        s->weight = V3(m->color2) * (eta * eta);
    }
    return true;
}
#endif
