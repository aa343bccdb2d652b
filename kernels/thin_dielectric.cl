/* Thin dielectric: a slab of index ior so thin that the light leaving it goes on where it came
 * in (no offset, no change of direction or medium). With R the Fresnel reflectance of one
 * interface at the incidence angle and T = 1 - R, the light bounces inside the slab and the
 * geometric series of the escaping parts sums to
 *     R' = R + T^2 R / (1 - R^2) = 2 R / (1 + R)   (reflected: the mirror direction),
 *     T' = 1 - R' = (1 - R) / (1 + R)            (transmitted: straight through, wi = -wo),
 * both delta lobes, picked with those probabilities, so the sample weights are the tints
 * (color = reflectance, color2 = transmittance). Light enters and leaves the slab by parallel
 * faces, so there is no total internal reflection and both sides behave the same; ior 1 gives
 * R = 0: everything passes. */

#ifdef HAS_MAT_THIN_DIELECTRIC
inline float thin_dielectric_reflectance(float cos_o, float ior) {
    if (ior == 1.0f) return 0.0f; /* index matched: exactly nothing (float32 Fresnel: ~1e-15) */
    float cos_t;
    float r = fresnel_dielectric(fabs(cos_o), 1.0f / ior, &cos_t);
    return 2.0f * r / (1.0f + r);
}

inline bool thin_dielectric_sample(MaterialRef m, float3 wo, float4 u,
                                   BsdfSample* s) {
    float r = thin_dielectric_reflectance(wo.z, m->ior);
    s->delta = 1;
    s->pdf = 0.0f;
    if (u.x < r) {
        s->wi = (float3)(-wo.x, -wo.y, wo.z);
        s->weight = V3(m->color);
    } else {
        s->wi = -wo;
        s->weight = V3(m->color2);
    }
    return true;
}
#endif
