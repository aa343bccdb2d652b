/* BSDF dispatch over the material types the scene uses (HAS_MAT_* flags). */

inline bool material_is_delta(MaterialRef m) {
    return m->type == MAT_METAL || m->type == MAT_DIELECTRIC || m->type == MAT_CONDUCTOR ||
           m->type == MAT_THIN_DIELECTRIC;
}

/* Materials that transmit light through the surface: the smooth, rough and thin dielectrics.
 * Their sampled directions may lie on the other side of the surface, so the integrators skip
 * the same-side test of reflected directions for them, and they are not two-sided. */
inline bool material_transmits(MaterialRef m) {
    return m->type == MAT_DIELECTRIC || m->type == MAT_ROUGH_DIELECTRIC ||
           m->type == MAT_THIN_DIELECTRIC;
}

/* Opaque materials are two-sided: the integrator flips the frame to the side of wo. */
inline bool material_is_two_sided(MaterialRef m) { return !material_transmits(m); }

inline bool bsdf_sample(MaterialRef m, float3 wo, float4 u, BsdfSample* s) {
    switch (m->type) {
#ifdef HAS_MAT_DIFFUSE
    case MAT_DIFFUSE: return diffuse_sample(m, wo, u, s);
#endif
#ifdef HAS_MAT_METAL
    case MAT_METAL: return metal_sample(m, wo, u, s);
#endif
#ifdef HAS_MAT_DIELECTRIC
    case MAT_DIELECTRIC: return dielectric_sample(m, wo, u, s);
#endif
#ifdef HAS_MAT_ROUGH_DIELECTRIC
    case MAT_ROUGH_DIELECTRIC: return rough_dielectric_sample(m, wo, u, s);
#endif
#ifdef HAS_MAT_THIN_DIELECTRIC
    case MAT_THIN_DIELECTRIC: return thin_dielectric_sample(m, wo, u, s);
#endif
#ifdef HAS_MAT_PHONG
    case MAT_PHONG: return phong_sample(m, wo, u, s);
#endif
#ifdef HAS_MAT_BLINN_PHONG
    case MAT_BLINN_PHONG: return blinn_phong_sample(m, wo, u, s);
#endif
#ifdef HAS_MAT_CONDUCTOR
    case MAT_CONDUCTOR: return conductor_sample(m, wo, u, s);
#endif
#ifdef HAS_MAT_ROUGH_CONDUCTOR
    case MAT_ROUGH_CONDUCTOR: return rough_conductor_sample(m, wo, u, s);
#endif
    default: return false;
    }
}

/* f(wo, wi) |cos theta_i|; zero for delta lobes. */
inline float3 bsdf_eval(MaterialRef m, float3 wo, float3 wi) {
    switch (m->type) {
#ifdef HAS_MAT_DIFFUSE
    case MAT_DIFFUSE: return diffuse_eval(m, wo, wi);
#endif
#ifdef HAS_MAT_PHONG
    case MAT_PHONG: return phong_eval(m, wo, wi);
#endif
#ifdef HAS_MAT_BLINN_PHONG
    case MAT_BLINN_PHONG: return blinn_phong_eval(m, wo, wi);
#endif
#ifdef HAS_MAT_ROUGH_CONDUCTOR
    case MAT_ROUGH_CONDUCTOR: return rough_conductor_eval(m, wo, wi);
#endif
#ifdef HAS_MAT_ROUGH_DIELECTRIC
    case MAT_ROUGH_DIELECTRIC: return rough_dielectric_eval(m, wo, wi);
#endif
    default: return (float3)(0.0f);
    }
}

inline float bsdf_pdf(MaterialRef m, float3 wo, float3 wi) {
    switch (m->type) {
#ifdef HAS_MAT_DIFFUSE
    case MAT_DIFFUSE: return diffuse_pdf(m, wo, wi);
#endif
#ifdef HAS_MAT_PHONG
    case MAT_PHONG: return phong_pdf(m, wo, wi);
#endif
#ifdef HAS_MAT_BLINN_PHONG
    case MAT_BLINN_PHONG: return blinn_phong_pdf(m, wo, wi);
#endif
#ifdef HAS_MAT_ROUGH_CONDUCTOR
    case MAT_ROUGH_CONDUCTOR: return rough_conductor_pdf(m, wo, wi);
#endif
#ifdef HAS_MAT_ROUGH_DIELECTRIC
    case MAT_ROUGH_DIELECTRIC: return rough_dielectric_pdf(m, wo, wi);
#endif
    default: return 0.0f;
    }
}

#ifdef TEST_BROKEN_BSDF_WEIGHT
/* The negative control of the stress matrix (tests/test_stress.py, pyrt/stress.py): every
 * sampled BSDF weight 5% too large. pyrt/flatten.py never sets this flag; only the test
 * passes it, and the code after this point calls the broken sampler instead. */
inline bool broken_bsdf_sample(MaterialRef m, float3 wo, float4 u, BsdfSample* s) {
    bool ok = bsdf_sample(m, wo, u, s);
    s->weight *= 1.05f;
    return ok;
}
#define bsdf_sample broken_bsdf_sample
#endif

#ifdef TEST_KERNELS /* tests/harness.py builds these; renders leave them out */
/* For tests: sample, evaluate and pdf of one material for a batch of (wo, u). */
__kernel void bsdf_sample_batch(__global const Material* materials, int material, int count,
                                __global const float* wo_in, __global const float4* u_in,
                                __global float* wi_out, __global float* weight_out,
                                __global float* pdf_out, __global float* eval_pdf_out,
                                __global float* eval_out) {
    int i = get_global_id(0);
    if (i >= count) return;
#ifdef HAS_TEXTURES
    Material copy = materials[material]; /* the BSDFs read private copies in textured builds */
    MaterialRef m = &copy;
#else
    MaterialRef m = &materials[material];
#endif
    float3 wo = vload3(i, wo_in);
    BsdfSample s;
    bool ok = bsdf_sample(m, wo, u_in[i], &s);
    vstore3(ok ? s.wi : (float3)(0.0f), i, wi_out);
    vstore3(ok ? s.weight : (float3)(0.0f), i, weight_out);
    pdf_out[i] = ok ? s.pdf : 0.0f;
    eval_pdf_out[i] = ok ? bsdf_pdf(m, wo, s.wi) : 0.0f;
    vstore3(ok ? bsdf_eval(m, wo, s.wi) : (float3)(0.0f), i, eval_out);
}

/* For tests: pdf and f cos of one material on a batch of (wo, wi) pairs. */
__kernel void bsdf_eval_batch(__global const Material* materials, int material, int count,
                              __global const float* wo_in, __global const float* wi_in,
                              __global float* pdf_out, __global float* eval_out) {
    int i = get_global_id(0);
    if (i >= count) return;
#ifdef HAS_TEXTURES
    Material copy = materials[material]; /* the BSDFs read private copies in textured builds */
    MaterialRef m = &copy;
#else
    MaterialRef m = &materials[material];
#endif
    float3 wo = vload3(i, wo_in), wi = vload3(i, wi_in);
    pdf_out[i] = bsdf_pdf(m, wo, wi);
    vstore3(bsdf_eval(m, wo, wi), i, eval_out);
}
#endif
