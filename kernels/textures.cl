/* Textures (pyrt/textures.py): a texture graph is a run of TextureNode records in post order,
 * evaluated at a surface point with a stack of values (OpenCL C has no recursion): each node
 * pops its inputs, which the nodes before it pushed, and pushes its result, so the graph's
 * value is what is left on the stack. Compiled only where the scene has textures. */

#ifdef HAS_TEXTURES
#ifndef TEXTURE_STACK_SIZE
#define TEXTURE_STACK_SIZE 4
#endif

/* A color as a number, as Blender converts a color socket into a float one: its luminance
 * with the Rec. 709 weights. */
inline float texture_gray(float3 c) { return 0.2126f * c.x + 0.7152f * c.y + 0.0722f * c.z; }

/* ---- coordinates ------------------------------------------------------------------------ */

/* The surface point in its primitive's object space, 3x4 matrix times (p, 1). */
inline float3 object_position(__global const TextureSpace* space, float3 p) {
    __global const float* m = space->to_object;
    return (float3)(m[0] * p.x + m[1] * p.y + m[2] * p.z + m[3],
                    m[4] * p.x + m[5] * p.y + m[6] * p.z + m[7],
                    m[8] * p.x + m[9] * p.y + m[10] * p.z + m[11]);
}

/* Blender's generated coordinates: the object's bounding box mapped onto [0, 1]^3. */
inline float3 generated_position(__global const TextureSpace* space, float3 object) {
    return (object - V3(space->generated_center)) * V3(space->generated_scale) + 0.5f;
}

/* darts' spherical uv of an object-space direction d: phi = atan2(-d.y, -d.x) + pi in
 * [0, 2 pi], theta = acos(d.z); u = phi / (2 pi) - 1/2 wrapped into [0, 1), v = 1 - theta / pi. */
inline float2 spherical_uv(float3 d) {
    float len = length(d);
    float cos_theta = len > 0.0f ? clamp(d.z / len, -1.0f, 1.0f) : 1.0f;
    float phi = atan2(-d.y, -d.x) + M_PI_F;
    float u = phi * (0.5f * M_1_PI_F) - 0.5f;
    u -= floor(u);
    return (float2)(u, 1.0f - acos(cos_theta) * M_1_PI_F);
}

/* Texture coordinates `kind` (COORD_*) at surface point sf. Without an object space (space
 * -1: the background, whose sf.p is the ray's direction) object and generated are sf.p.
 * WORLD_OFFSET: the scene was flattened relative to the camera (pyrt/flatten.py world_offset),
 * and a surface point's world position is sf.p + WORLD_OFFSET; object spaces include it. */
inline float3 texture_coordinate(const SceneData* scene, const Surface* sf, int kind) {
#ifdef WORLD_OFFSET
    if (kind == COORD_WORLD) return sf->space < 0 ? sf->p : sf->p + WORLD_OFFSET;
#else
    if (kind == COORD_WORLD) return sf->p;
#endif
    if (kind == COORD_NORMAL) return sf->ns;
    if (sf->space < 0) return kind == COORD_UV ? (float3)(sf->uv, 0.0f) : sf->p;
    __global const TextureSpace* space = &scene->texture_spaces[sf->space];
    float3 object = object_position(space, sf->p);
    if (kind == COORD_OBJECT) return object;
    float3 generated = generated_position(space, object);
    if (kind == COORD_GENERATED) return generated;
    /* uv: the triangle's; a sphere's spherical uv; a quad's or disk's generated x, y */
    if (space->kind == SPACE_SPHERE) return (float3)(spherical_uv(object), 0.0f);
    if (space->kind == SPACE_MESH) return (float3)(sf->uv, 0.0f);
    return (float3)(generated.x, generated.y, 0.0f);
}

/* ---- images ----------------------------------------------------------------------------- */

/* Texel k (row by row) of image `img` as float RGBA, from its storage format (pyrt/texels.py):
 * 8-bit codes read the decode tables at words 0-255 (sRGB) and 256-511 (linear, also alpha),
 * which hold exactly the floats the loader made; each format compiles where a scene has it. */
inline float4 texel_fetch(const SceneData* scene, __global const TextureImage* img, int k) {
    __global const float* words = (__global const float*)scene->texels;
#if defined(HAS_TEXELS_RGBA8) || defined(HAS_TEXELS_GRAY8)
    __global const float* decode = words + ((img->format & TEXEL_SRGB) ? 0 : 256);
#endif
    int format = img->format & TEXEL_FORMAT_MASK;
#ifdef HAS_TEXELS_RGBA8
    if (format == TEXEL_RGBA8) {
        uchar4 c = ((__global const uchar4*)(words + img->offset))[k];
        return (float4)(decode[c.x], decode[c.y], decode[c.z], words[256 + c.w]);
    }
#endif
#ifdef HAS_TEXELS_GRAY8
    if (format == TEXEL_GRAY8) {
        float g = decode[((__global const uchar*)(words + img->offset))[k]];
        return (float4)(g, g, g, 1.0f);
    }
#endif
#ifdef HAS_TEXELS_GRAY32F
    if (format == TEXEL_GRAY32F) {
        float g = words[img->offset + k];
        return (float4)(g, g, g, 1.0f);
    }
#endif
    return ((__global const float4*)(words + img->offset))[k];
}

/* Column (or row) i of an image n texels wide under the extension mode: repeat wraps it, CLAMP
 * (Blender's EXTEND) clamps it to the border, black (CLIP) gives -1 outside the image. */
inline int texel_index(int i, int n, int mode) {
    if (mode & TEX_IMAGE_BLACK) return (i < 0 || i >= n) ? -1 : i;
    if (mode & TEX_IMAGE_CLAMP) return clamp(i, 0, n - 1);
    if ((uint)i < (uint)n) return i; /* inside: no division (an envmap lookup's 10%) */
    i %= n;
    return i < 0 ? i + n : i;
}

/* texel_index(i + 1, n, mode) given i0 = texel_index(i, n, mode), without a second division. */
inline int texel_next(int i0, int i, int n, int mode) {
    if (mode & (TEX_IMAGE_BLACK | TEX_IMAGE_CLAMP)) return texel_index(i + 1, n, mode);
    return i0 + 1 == n ? 0 : i0 + 1;
}

/* Texel (i, j) (j = 0 the bottom row; indices from texel_index): 0 outside the image. */
inline float4 texel_at(const SceneData* scene, __global const TextureImage* img, int i, int j) {
    return (i < 0 || j < 0) ? (float4)(0.0f) : texel_fetch(scene, img, j * img->width + i);
}

/* The image at (x, y) in [0, 1]^2 over the image (outside: extension mode_x along x, mode_y
 * along y), as Cycles samples: texel (i, j) covers [i / w, (i + 1) / w) x [j / h, (j + 1) / h);
 * closest returns the texel that contains the point, linear blends the four texels whose
 * centres surround it. Image textures and the environment map (kernels/lights.cl) share it. */
inline float4 image_sample(const SceneData* scene, __global const TextureImage* img, float x,
                           float y, int mode_x, int mode_y, bool linear) {
    int w = img->width, h = img->height;
    float fx = x * (float)w, fy = y * (float)h;
    if (!linear) {
        return texel_at(scene, img, texel_index((int)FLOORF(fx), w, mode_x),
                        texel_index((int)FLOORF(fy), h, mode_y));
    }
    fx -= 0.5f;
    fy -= 0.5f;
    float ix = FLOORF(fx), iy = FLOORF(fy);
    float tx = fx - ix, ty = fy - iy;
    int i = (int)ix, j = (int)iy;
    int i0 = texel_index(i, w, mode_x), i1 = texel_next(i0, i, w, mode_x);
    int j0 = texel_index(j, h, mode_y), j1 = texel_next(j0, j, h, mode_y);
    float4 bottom = mix(texel_at(scene, img, i0, j0), texel_at(scene, img, i1, j0), tx);
    float4 top = mix(texel_at(scene, img, i0, j1), texel_at(scene, img, i1, j1), tx);
    return mix(bottom, top, ty);
}

/* Image `image` of the table at (x, y) under its node's mode (TEX_IMAGE_*). */
inline float4 image_lookup(const SceneData* scene, int image, float x, float y, int mode) {
    return image_sample(scene, &scene->texture_images[image], x, y, mode, mode,
                        (mode & TEX_IMAGE_LINEAR) != 0);
}

/* ---- procedural ------------------------------------------------------------------------- */

/* Cycles' checker: p nudged by (p + 1e-6) 0.999999 against rounding at whole numbers, then
 * with i, j, k the absolute values of floor(p): the first color where (i mod 2 == j mod 2)
 * == k mod 2. */
inline bool checker_first(float3 p) {
    p = (p + 0.000001f) * 0.999999f;
    int i = abs((int)floor(p.x)), j = abs((int)floor(p.y)), k = abs((int)floor(p.z));
    return ((i & 1) == (j & 1)) == (k & 1);
}

/* An integer hash of a lattice point: the corners' coordinates mixed by odd multipliers, then
 * the "lowbias32" finalizer (C. Wellons) to spread every input bit over the output. */
inline uint lattice_hash(int x, int y, int z) {
    uint h = (uint)x * 0x8da6b343u ^ (uint)y * 0xd8163841u ^ (uint)z * 0xcb1ab31fu;
    h ^= h >> 16;
    h *= 0x7feb352du;
    h ^= h >> 15;
    h *= 0x846ca68bu;
    h ^= h >> 16;
    return h;
}

/* dot(g, d) for the gradient g of Perlin's improved noise picked by h: one of the 12
 * directions to the edges of a cube, (+-1, +-1, 0) and its permutations. */
inline float lattice_gradient(uint h, float3 d) {
    switch (h % 12u) {
    case 0: return d.x + d.y;
    case 1: return -d.x + d.y;
    case 2: return d.x - d.y;
    case 3: return -d.x - d.y;
    case 4: return d.x + d.z;
    case 5: return -d.x + d.z;
    case 6: return d.x - d.z;
    case 7: return -d.x - d.z;
    case 8: return d.y + d.z;
    case 9: return -d.y + d.z;
    case 10: return d.y - d.z;
    default: return -d.y - d.z;
    }
}

/* Perlin's improved noise (2002): the gradients' ramps at the 8 corners of p's lattice cell,
 * blended with the quintic fade 6 t^5 - 15 t^4 + 10 t^3 of p's offsets in the cell. */
inline float perlin_noise(float3 p) {
    float3 cell = floor(p);
    float3 f = p - cell;
    float3 u = f * f * f * (f * (f * 6.0f - 15.0f) + 10.0f);
    int x = (int)cell.x, y = (int)cell.y, z = (int)cell.z;
    float c[8];
    for (int k = 0; k < 8; ++k) {
        int dx = k & 1, dy = (k >> 1) & 1, dz = k >> 2;
        c[k] = lattice_gradient(lattice_hash(x + dx, y + dy, z + dz),
                                f - (float3)((float)dx, (float)dy, (float)dz));
    }
    float x00 = mix(c[0], c[1], u.x), x10 = mix(c[2], c[3], u.x);
    float x01 = mix(c[4], c[5], u.x), x11 = mix(c[6], c[7], u.x);
    return mix(mix(x00, x10, u.y), mix(x01, x11, u.y), u.z);
}

/* Turbulence as in Shirley's "Ray Tracing: The Next Week" (darts' Perlin::turb): the absolute
 * value of 7 octaves of noise, each at twice the frequency and half the weight of the last. */
inline float turbulence(float3 p) {
    float sum = 0.0f, weight = 1.0f;
    for (int octave = 0; octave < 7; ++octave) {
        sum += weight * perlin_noise(p);
        weight *= 0.5f;
        p *= 2.0f;
    }
    return fabs(sum);
}

/* darts' marble: t = (1 + sin(scale p.z + 10 turbulence(p))) / 2, (1 - t) veins + t base. */
inline float3 marble(float3 p, float scale, float3 veins, float3 base) {
    float t = 0.5f * (1.0f + sin(scale * p.z + 10.0f * turbulence(p)));
    return mix(veins, base, t);
}

/* ---- view-dependent inputs, operations, procedural patterns (phase 2) -------------------- */

/* A number input from a stack value: equal components (every number pyrt pushes, a gray)
 * exactly as they are, else the color's luminance (Blender's color-to-float conversion). */
inline float texture_value(float3 c) {
    return (c.x == c.y && c.y == c.z) ? c.x : texture_gray(c);
}

/* The dielectric Fresnel reflectance of unpolarized light without the refracted direction
 * (the closed form Cycles' fresnel_dielectric_cos uses): c = |cos| of the angle of incidence,
 * eta = n_transmitted / n_incident; g^2 = eta^2 - 1 + c^2 (<= 0: total internal reflection,
 * 1), A = (g - c) / (g + c), B = (c (g + c) - 1) / (c (g - c) + 1), F = A^2 (1 + B^2) / 2. */
inline float texture_fresnel_cos(float c, float eta) {
    float g2 = eta * eta - 1.0f + c * c;
    if (!(g2 > 0.0f)) return 1.0f;
    float g = sqrt(g2);
    float a = (g - c) / (g + c);
    float b = (c * (g + c) - 1.0f) / (c * (g - c) + 1.0f);
    return 0.5f * a * a * (1.0f + b * b);
}

/* |cos| between the shading normal and the direction to the viewer. */
inline float texture_view_cos(const Surface* sf) {
    float len = length(sf->wo);
    return len > 0.0f ? fmin(fabs(dot(sf->ns, sf->wo)) / len, 1.0f) : 1.0f;
}

/* Blender's Fresnel node: eta = max(ior, 1e-5), inverted where the viewer is behind the
 * geometric normal (leaving the dielectric), F(|n_s . wo|, eta). */
inline float texture_fresnel(const Surface* sf, float ior) {
    float eta = fmax(ior, 1e-5f);
    if (dot(sf->ng, sf->wo) < 0.0f) eta = 1.0f / eta;
    return texture_fresnel_cos(texture_view_cos(sf), eta);
}

/* Blender's Layer Weight "Facing": 1 - |n_s . wo|^e, e = 1 at blend 1/2; otherwise blend b
 * clamped to [0, 1 - 1e-5] and e = 2 b below 1/2, 1 / (2 (1 - b)) above. */
inline float texture_facing(const Surface* sf, float blend) {
    float f = texture_view_cos(sf);
    if (blend != 0.5f) {
        blend = clamp(blend, 0.0f, 1.0f - 1e-5f);
        f = pow(f, blend < 0.5f ? 2.0f * blend : 0.5f / (1.0f - blend));
    }
    return 1.0f - f;
}

/* One channel of the blend types whose formula branches per channel (Blender's MixRGB):
 * s = 1 - t throughout. */
inline float texture_blend1(int blend, float t, float a, float b) {
    float s = 1.0f - t;
    switch (blend) {
    case TEX_BLEND_DIVIDE: return b != 0.0f ? s * a + t * a / b : a; /* a where b is 0 */
    case TEX_BLEND_OVERLAY: /* multiply below 1/2, screen above, each with 2 t */
        return a < 0.5f ? a * (s + 2.0f * t * b) : 1.0f - (s + 2.0f * t * (1.0f - b)) * (1.0f - a);
    case TEX_BLEND_DODGE: { /* a / (1 - t b), capped at 1; 0 stays 0 */
        if (a == 0.0f) return a;
        float d = 1.0f - t * b;
        return d <= 0.0f ? 1.0f : fmin(a / d, 1.0f);
    }
    case TEX_BLEND_BURN: { /* 1 - (1 - a) / (s + t b), in [0, 1] */
        float d = s + t * b;
        return d <= 0.0f ? 0.0f : clamp(1.0f - (1.0f - a) / d, 0.0f, 1.0f);
    }
    default: return a;
    }
}

/* Blender's color Mix (MixRGB) of a and b by t, blend type `blend`. With s = 1 - t and
 * lerp(x) = s a + t x: mix lerp(b); add a + t b; multiply a (s + t b); subtract a - t b;
 * screen 1 - (s + t (1 - b)) (1 - a); difference lerp(|a - b|); exclusion max(lerp(a + b - 2 a
 * b), 0); darken lerp(min(a, b)); lighten lerp(max(a, b)); soft light s a + t ((1 - a) b a + a
 * (1 - (1 - b) (1 - a))); linear light a + t (2 b - 1); divide, overlay, dodge and burn by
 * channel (texture_blend1). */
inline float3 texture_mix_hsv(int blend, float t, float3 a, float3 b); /* below */
inline float3 texture_mix(int blend, float t, float3 a, float3 b) {
    float s = 1.0f - t;
    switch (blend) {
    case TEX_BLEND_ADD: return a + t * b;
    case TEX_BLEND_MULTIPLY: return a * (s + t * b);
    case TEX_BLEND_SUBTRACT: return a - t * b;
    case TEX_BLEND_SCREEN: return 1.0f - (s + t * (1.0f - b)) * (1.0f - a);
    case TEX_BLEND_DIFFERENCE: return s * a + t * fabs(a - b);
    case TEX_BLEND_EXCLUSION: return fmax(s * a + t * (a + b - 2.0f * a * b), 0.0f);
    case TEX_BLEND_DARKEN: return s * a + t * fmin(a, b);
    case TEX_BLEND_LIGHTEN: return s * a + t * fmax(a, b);
    case TEX_BLEND_SOFT_LIGHT:
        return s * a + t * ((1.0f - a) * b * a + a * (1.0f - (1.0f - b) * (1.0f - a)));
    case TEX_BLEND_LINEAR_LIGHT: return a + t * (2.0f * b - 1.0f);
    case TEX_BLEND_DIVIDE:
    case TEX_BLEND_OVERLAY:
    case TEX_BLEND_DODGE:
    case TEX_BLEND_BURN:
        return (float3)(texture_blend1(blend, t, a.x, b.x), texture_blend1(blend, t, a.y, b.y),
                        texture_blend1(blend, t, a.z, b.z));
    case TEX_BLEND_HUE:
    case TEX_BLEND_SATURATION:
    case TEX_BLEND_VALUE:
    case TEX_BLEND_COLOR: return texture_mix_hsv(blend, t, a, b);
    default: return s * a + t * b;
    }
}

/* Bob Jenkins' lookup3 hash of 2 or 3 words (hashword with initval 13, as Cycles hashes its
 * noise lattice): a = b = c = 0xdeadbeef + 4 n + 13, the words added to a, b (and c), then
 * lookup3's final avalanche of (a, b, c); the hash is c. */
inline uint jenkins_final(uint a, uint b, uint c) {
    c ^= b; c -= rotate(b, 14u);
    a ^= c; a -= rotate(c, 11u);
    b ^= a; b -= rotate(a, 25u);
    c ^= b; c -= rotate(b, 16u);
    a ^= c; a -= rotate(c, 4u);
    b ^= a; b -= rotate(a, 14u);
    c ^= b; c -= rotate(b, 24u);
    return c;
}
inline uint jenkins_hash3(uint x, uint y, uint z) {
    uint a = 0xdeadbeefu + (3u << 2) + 13u;
    return jenkins_final(a + x, a + y, a + z);
}
inline uint jenkins_hash2(uint x, uint y) {
    uint a = 0xdeadbeefu + (2u << 2) + 13u;
    return jenkins_final(a + x, a + y, a);
}
/* lookup3's mix of (a, b, c), for the 4-word hash. */
inline void jenkins_mix(uint* a, uint* b, uint* c) {
    *a -= *c; *a ^= rotate(*c, 4u); *c += *b;
    *b -= *a; *b ^= rotate(*a, 6u); *a += *c;
    *c -= *b; *c ^= rotate(*b, 8u); *b += *a;
    *a -= *c; *a ^= rotate(*c, 16u); *c += *b;
    *b -= *a; *b ^= rotate(*a, 19u); *a += *c;
    *c -= *b; *c ^= rotate(*b, 4u); *b += *a;
}
inline uint jenkins_hash1(uint x) {
    uint a = 0xdeadbeefu + (1u << 2) + 13u;
    return jenkins_final(a + x, a, a);
}
inline uint jenkins_hash4(uint x, uint y, uint z, uint w) {
    uint a = 0xdeadbeefu + (4u << 2) + 13u, b = a, c = a;
    a += x;
    b += y;
    c += z;
    jenkins_mix(&a, &b, &c);
    return jenkins_final(a + w, b, c);
}

/* Cycles' gradient at a lattice corner: h = hash & 15 picks u = (h < 8 ? x : y) and v = (h < 4
 * ? y : h == 12 or 14 ? x : z), signs from bits 0 and 1: +-u +-v (Perlin's 12 cube-edge
 * directions, 4 of them twice). */
inline float noise_gradient(uint hash, float x, float y, float z) {
    uint h = hash & 15u;
    float u = h < 8u ? x : y;
    float v = h < 4u ? y : ((h == 12u || h == 14u) ? x : z);
    return ((h & 1u) ? -u : u) + ((h & 2u) ? -v : v);
}

/* Cycles' signed Perlin noise: the 8 corner gradients of p's lattice cell (hashed by their
 * integer coordinates) blended trilinearly with the quintic fade 6 t^5 - 15 t^4 + 10 t^3 of
 * p's offsets, times 0.982 (Cycles' 3D scale to about [-1, 1]); non-finite results are 0. */
inline float cycles_snoise(float3 p) {
    float3 cell = floor(p);
    float3 f = p - cell;
    float3 w = f * f * f * (f * (f * 6.0f - 15.0f) + 10.0f);
    int x = (int)cell.x, y = (int)cell.y, z = (int)cell.z;
    float c[8];
    for (int k = 0; k < 8; ++k) {
        int dx = k & 1, dy = (k >> 1) & 1, dz = k >> 2;
        c[k] = noise_gradient(jenkins_hash3((uint)(x + dx), (uint)(y + dy), (uint)(z + dz)),
                              f.x - (float)dx, f.y - (float)dy, f.z - (float)dz);
    }
    float x00 = (1.0f - w.x) * c[0] + w.x * c[1], x10 = (1.0f - w.x) * c[2] + w.x * c[3];
    float x01 = (1.0f - w.x) * c[4] + w.x * c[5], x11 = (1.0f - w.x) * c[6] + w.x * c[7];
    float y0 = (1.0f - w.y) * x00 + w.y * x10, y1 = (1.0f - w.y) * x01 + w.y * x11;
    float r = 0.982f * ((1.0f - w.z) * y0 + w.z * y1);
    return isfinite(r) ? r : 0.0f;
}

#ifdef HAS_TEX_FRACTAL_NOISE
/* Cycles' gradients of 1D, 2D and 4D Perlin noise at a lattice corner (grad1: +-(1 + (h & 7))
 * x with h = hash & 15; grad2: +-u +-2v with h = hash & 7, (u, v) = (x, y) for h < 4, else
 * (y, x); grad4: +-u +-v +-s with h = hash & 31, u = h < 24 ? x : y, v = h < 16 ? y : z,
 * s = h < 8 ? z : w; the signs from bits 0, 1 (and 2 for grad1's 8, grad4's 4)). */
inline float noise_gradient1(uint hash, float x) {
    uint h = hash & 15u;
    float g = (float)(1u + (h & 7u));
    return ((h & 8u) ? -g : g) * x;
}
inline float noise_gradient2(uint hash, float x, float y) {
    uint h = hash & 7u;
    float u = h < 4u ? x : y;
    float v = 2.0f * (h < 4u ? y : x);
    return ((h & 1u) ? -u : u) + ((h & 2u) ? -v : v);
}
inline float noise_gradient4(uint hash, float x, float y, float z, float w) {
    uint h = hash & 31u;
    float u = h < 24u ? x : y;
    float v = h < 16u ? y : z;
    float s = h < 8u ? z : w;
    return ((h & 1u) ? -u : u) + ((h & 2u) ? -v : v) + ((h & 4u) ? -s : s);
}

inline float noise_fade(float t) { return t * t * t * (t * (t * 6.0f - 15.0f) + 10.0f); }

/* Cycles' signed Perlin noise in 1D, 2D and 4D: the corner gradients blended with the fade of
 * the offsets (1D: a + u (b - a); 2D: Cycles' bi_mix; 4D: its quad_mix, two tri_mixes and
 * a + w (b - a)), times 0.25, 0.6616 and 0.8344 (Cycles' scales to about [-1, 1]);
 * non-finite results are 0. */
inline float cycles_snoise1(float p) {
    float cell = floor(p), f = p - cell;
    int x = (int)cell;
    float a = noise_gradient1(jenkins_hash1((uint)x), f);
    float b = noise_gradient1(jenkins_hash1((uint)(x + 1)), f - 1.0f);
    float r = a + noise_fade(f) * (b - a);
    return isfinite(r) ? 0.25f * r : 0.0f;
}
inline float cycles_snoise2(float2 p) {
    float2 cell = floor(p), f = p - cell;
    int x = (int)cell.x, y = (int)cell.y;
    float c0 = noise_gradient2(jenkins_hash2((uint)x, (uint)y), f.x, f.y);
    float c1 = noise_gradient2(jenkins_hash2((uint)(x + 1), (uint)y), f.x - 1.0f, f.y);
    float c2 = noise_gradient2(jenkins_hash2((uint)x, (uint)(y + 1)), f.x, f.y - 1.0f);
    float c3 = noise_gradient2(jenkins_hash2((uint)(x + 1), (uint)(y + 1)), f.x - 1.0f,
                               f.y - 1.0f);
    float u = noise_fade(f.x), v = noise_fade(f.y), u1 = 1.0f - u;
    float r = (1.0f - v) * (c0 * u1 + c1 * u) + v * (c2 * u1 + c3 * u);
    return isfinite(r) ? 0.6616f * r : 0.0f;
}
inline float cycles_snoise4(float4 p) {
    float4 cell = floor(p), f = p - cell;
    int4 i = convert_int4(cell);
    float c[16];
    for (int k = 0; k < 16; ++k) {
        int dx = k & 1, dy = (k >> 1) & 1, dz = (k >> 2) & 1, dw = k >> 3;
        c[k] = noise_gradient4(
            jenkins_hash4((uint)(i.x + dx), (uint)(i.y + dy), (uint)(i.z + dz), (uint)(i.w + dw)),
            f.x - (float)dx, f.y - (float)dy, f.z - (float)dz, f.w - (float)dw);
    }
    float x = noise_fade(f.x), y = noise_fade(f.y), z = noise_fade(f.z), w = noise_fade(f.w);
    float x1 = 1.0f - x, y1 = 1.0f - y, z1 = 1.0f - z;
    float t[2];
    for (int h = 0; h < 2; ++h) { /* Cycles' tri_mix of the corners of w = h */
        const float* v = c + 8 * h;
        t[h] = z1 * (y1 * (v[0] * x1 + v[1] * x) + y * (v[2] * x1 + v[3] * x)) +
               z * (y1 * (v[4] * x1 + v[5] * x) + y * (v[6] * x1 + v[7] * x));
    }
    float r = t[0] + w * (t[1] - t[0]);
    return isfinite(r) ? 0.8344f * r : 0.0f;
}
#endif

/* Cycles' signed noise of p's first `dims` components (1, 2 and 4 with HAS_TEX_FRACTAL_NOISE:
 * the fractal noise node; everything else is 3D). */
inline float snoise_n(int dims, float4 p) {
#ifdef HAS_TEX_FRACTAL_NOISE
    if (dims == 1) return cycles_snoise1(p.x);
    if (dims == 2) return cycles_snoise2(p.xy);
    if (dims == 4) return cycles_snoise4(p);
#endif
    return cycles_snoise(p.xyz);
}

/* Cycles' fractal Brownian motion: octaves i = 0..floor(d) of snoise(l^i p) with amplitudes
 * r^i (d = detail, r = roughness, l = lacunarity), and for a fractional detail one more octave
 * blended in by frac(d). Normalized: each partial sum s maps to s / (sum of amplitudes) / 2 +
 * 1/2 before the blend (Blender 4's normalize, the only form of Blender 3). */
inline float noise_fbm(int dims, float4 p, float detail, float roughness, float lacunarity,
                       bool normalize) {
    float scale = 1.0f, amp = 1.0f, max_amp = 0.0f, sum = 0.0f;
    int octaves = (int)detail;
    for (int i = 0; i <= octaves; ++i) {
        sum += amp * snoise_n(dims, scale * p);
        max_amp += amp;
        amp *= roughness;
        scale *= lacunarity;
    }
    float rest = detail - floor(detail);
    if (rest != 0.0f) {
        float sum2 = sum + amp * snoise_n(dims, scale * p);
        return normalize ? mix(0.5f * sum / max_amp + 0.5f, 0.5f * sum2 / (max_amp + amp) + 0.5f,
                               rest)
                         : mix(sum, sum2, rest);
    }
    return normalize ? 0.5f * sum / max_amp + 0.5f : sum;
}

/* Cycles' per-seed offset of the noise domain: 100 + 100 u per component, u =
 * jenkins_hash2(bits of seed, bits of the component index as a float) / (2^32 - 1). */
inline float3 noise_offset(float seed) {
    float3 o;
    o.x = (float)jenkins_hash2(as_uint(seed), as_uint(0.0f)) / 4294967295.0f;
    o.y = (float)jenkins_hash2(as_uint(seed), as_uint(1.0f)) / 4294967295.0f;
    o.z = (float)jenkins_hash2(as_uint(seed), as_uint(2.0f)) / 4294967295.0f;
    return 100.0f + 100.0f * o;
}

/* Cycles' 3D Noise Texture at p (the vector times scale): the detail clamped to [0, 15], the
 * roughness and lacunarity to >= 0; a distortion k moves p by k (snoise(p + offset(0)),
 * snoise(p + offset(1)), snoise(p + offset(2))); the value is fbm(p), the color (fbm(p),
 * fbm(p + offset(3)), fbm(p + offset(4))). */
inline float3 noise_texture(float3 p, float detail, float roughness, float distortion,
                            float lacunarity, int mode) {
    detail = clamp(detail, 0.0f, 15.0f);
    roughness = fmax(roughness, 0.0f);
    lacunarity = fmax(lacunarity, 0.0f);
    bool normalize = (mode & TEX_NOISE_NORMALIZE) != 0;
    if (distortion != 0.0f) {
        p += distortion * (float3)(cycles_snoise(p + noise_offset(0.0f)),
                                   cycles_snoise(p + noise_offset(1.0f)),
                                   cycles_snoise(p + noise_offset(2.0f)));
    }
    float value = noise_fbm(3, (float4)(p, 0.0f), detail, roughness, lacunarity, normalize);
    if (!(mode & TEX_NOISE_COLOR)) return (float3)(value);
    return (float3)(
        value,
        noise_fbm(3, (float4)(p + noise_offset(3.0f), 0.0f), detail, roughness, lacunarity, normalize),
        noise_fbm(3, (float4)(p + noise_offset(4.0f), 0.0f), detail, roughness, lacunarity, normalize));
}

/* Cycles' Gradient Texture of p = (x, y, z), clamped to [0, 1]: linear x; quadratic max(x,
 * 0)^2; easing 3 r^2 - 2 r^3 with r = x in [0, 1]; diagonal (x + y) / 2; radial atan2(y, x) /
 * (2 pi) + 1/2; spherical max(0.999999 - |p|, 0) and quadratic sphere its square. */
inline float gradient_texture(int kind, float3 p) {
    float f;
    switch (kind) {
    case TEX_GRADIENT_QUADRATIC: f = fmax(p.x, 0.0f); f *= f; break;
    case TEX_GRADIENT_EASING: {
        float r = clamp(p.x, 0.0f, 1.0f);
        f = (3.0f - 2.0f * r) * r * r;
        break;
    }
    case TEX_GRADIENT_DIAGONAL: f = 0.5f * (p.x + p.y); break;
    case TEX_GRADIENT_RADIAL: f = atan2(p.y, p.x) * (0.5f * M_1_PI_F) + 0.5f; break;
    case TEX_GRADIENT_SPHERICAL: f = fmax(0.999999f - length(p), 0.0f); break;
    case TEX_GRADIENT_QUADRATIC_SPHERE: f = fmax(0.999999f - length(p), 0.0f); f *= f; break;
    default: f = p.x; break;
    }
    return clamp(f, 0.0f, 1.0f);
}

/* Element k of a color ramp whose data records start at d: (position, r, g, b, alpha). */
inline float ramp_position(__global const TextureNode* d, int k) {
    return d[k >> 1].params[5 * (k & 1)];
}
inline float4 ramp_color(__global const TextureNode* d, int k) {
    __global const float* e = d[k >> 1].params + 5 * (k & 1);
    return (float4)(e[1], e[2], e[3], e[4]);
}

/* Blender's color ramp (its colorband evaluation) of n elements sorted by position at t,
 * clamped to [0, 1]: before the first element its color, after the last the last's; else,
 * with left the last element at or before t and right the next: constant gives left, linear
 * lerp(left, right, f) with f = (t - pos_left) / (pos_right - pos_left), ease the same with
 * 3 f^2 - 2 f^3 (b-spline and cardinal are parsed as linear). Equal positions make a step: t at
 * the shared position takes the later one. */
inline float4 color_ramp(__global const TextureNode* d, int n, int interpolation, float t) {
    t = fmin(fmax(t, 0.0f), 1.0f);
    if (n == 1 || t <= ramp_position(d, 0)) return ramp_color(d, 0);
    int right = 1;
    while (right < n && ramp_position(d, right) <= t) ++right;
    if (right == n) return ramp_color(d, n - 1);
    float4 left = ramp_color(d, right - 1);
    if (interpolation == TEX_RAMP_CONSTANT) return left;
    float p0 = ramp_position(d, right - 1);
    float f = (t - p0) / (ramp_position(d, right) - p0);
    if (interpolation == TEX_RAMP_EASE) f = (3.0f - 2.0f * f) * f * f;
    return mix(left, ramp_color(d, right), f);
}

/* ---- math, white noise, wave, brick, separate (phase 3) ----------------------------------- */

/* Blender's Math node as Cycles evaluates it (svm_math), with Cycles' safe functions: divide,
 * modulo, snap and ping-pong give 0 where the divisor is 0; power: a^0 = 1 (0^0 too), 0^b = 0
 * (negative b too, as Cycles 5 renders it), 0 for a negative base and a non-integer exponent,
 * +-|a|^b for a negative base by the exponent's parity; logarithm 0 where
 * a <= 0 or the base b <= 0; sqrt of max(a, 0); inverse sqrt 0 where a <= 0; arcsine and
 * arccosine of a clamped to [-1, 1]; sign 0 at 0; modulo is C's fmod (the sign of a), floored
 * modulo a - floor(a / b) b; round floor(a + 1/2); wrap a - (b - c) floor((a - c) / (b - c))
 * (c where b == c); compare 1 where a == b or |a - b| <= max(c, FLT_EPSILON); smooth min
 * min(a, b) - h^3 c / 6 with h = max(c - |a - b|, 0) / c (min(a, b) where c == 0), smooth
 * max its mirror -smin(-a, -b, c). */
inline float math_safe_divide(float a, float b) { return b != 0.0f ? a / b : 0.0f; }
inline float math_smooth_min(float a, float b, float k) {
    if (k == 0.0f) return fmin(a, b);
    float h = fmax(k - fabs(a - b), 0.0f) / k;
    return fmin(a, b) - h * h * h * k * (1.0f / 6.0f);
}
inline float texture_math(int op, float a, float b, float c) {
    switch (op) {
    case TEX_MATH_ADD: return a + b;
    case TEX_MATH_SUBTRACT: return a - b;
    case TEX_MATH_MULTIPLY: return a * b;
    case TEX_MATH_DIVIDE: return math_safe_divide(a, b);
    case TEX_MATH_MULTIPLY_ADD: return a * b + c;
    case TEX_MATH_POWER: /* Cycles' safe_powf and compatible_powf */
        if (b == 0.0f) return 1.0f;
        if (a == 0.0f) return 0.0f;
        if (a < 0.0f) {
            if (b != (float)(int)b) return 0.0f;
            float r = pow(-a, b);
            return fmod(-b, 2.0f) == 0.0f ? r : -r;
        }
        return pow(a, b);
    case TEX_MATH_LOGARITHM: return (a <= 0.0f || b <= 0.0f) ? 0.0f : math_safe_divide(log(a), log(b));
    case TEX_MATH_SQRT: return sqrt(fmax(a, 0.0f));
    case TEX_MATH_INVERSE_SQRT: return a > 0.0f ? 1.0f / sqrt(a) : 0.0f;
    case TEX_MATH_ABSOLUTE: return fabs(a);
    case TEX_MATH_EXPONENT: return exp(a);
    case TEX_MATH_MINIMUM: return fmin(a, b);
    case TEX_MATH_MAXIMUM: return fmax(a, b);
    case TEX_MATH_LESS_THAN: return a < b ? 1.0f : 0.0f;
    case TEX_MATH_GREATER_THAN: return a > b ? 1.0f : 0.0f;
    case TEX_MATH_SIGN: return a == 0.0f ? 0.0f : (a < 0.0f ? -1.0f : 1.0f);
    case TEX_MATH_COMPARE: return (a == b || fabs(a - b) <= fmax(c, FLT_EPSILON)) ? 1.0f : 0.0f;
    case TEX_MATH_SMOOTH_MIN: return math_smooth_min(a, b, c);
    case TEX_MATH_SMOOTH_MAX: return -math_smooth_min(-a, -b, c);
    case TEX_MATH_ROUND: return floor(a + 0.5f);
    case TEX_MATH_FLOOR: return floor(a);
    case TEX_MATH_CEIL: return ceil(a);
    case TEX_MATH_TRUNC: return a >= 0.0f ? floor(a) : ceil(a);
    case TEX_MATH_FRACT: return a - floor(a);
    case TEX_MATH_MODULO: return b != 0.0f ? fmod(a, b) : 0.0f;
    case TEX_MATH_FLOORED_MODULO: return b != 0.0f ? a - floor(a / b) * b : 0.0f;
    case TEX_MATH_WRAP: {
        float range = b - c;
        return range != 0.0f ? a - range * floor((a - c) / range) : c;
    }
    case TEX_MATH_SNAP: return floor(math_safe_divide(a, b)) * b;
    case TEX_MATH_PINGPONG: {
        if (b == 0.0f) return 0.0f;
        float t = (a - b) / (b * 2.0f);
        return fabs((t - floor(t)) * b * 2.0f - b);
    }
    case TEX_MATH_SINE: return sin(a);
    case TEX_MATH_COSINE: return cos(a);
    case TEX_MATH_TANGENT: return tan(a);
    case TEX_MATH_ARCSINE: return asin(clamp(a, -1.0f, 1.0f));
    case TEX_MATH_ARCCOSINE: return acos(clamp(a, -1.0f, 1.0f));
    case TEX_MATH_ARCTANGENT: return atan(a);
    case TEX_MATH_ARCTAN2: return atan2(a, b);
    case TEX_MATH_SINH: return sinh(a);
    case TEX_MATH_COSH: return cosh(a);
    case TEX_MATH_TANH: return tanh(a);
    case TEX_MATH_RADIANS: return a * (M_PI_F / 180.0f);
    case TEX_MATH_DEGREES: return a * (180.0f / M_PI_F);
    default: return 0.0f;
    }
}

/* Cycles' hash of 1 to 4 floats to [0, 1]: lookup3 of their bit patterns, times 2^-32. */
inline float hash_floats(int count, float x, float y, float z, float w) {
    uint h;
    switch (count) {
    case 1: h = jenkins_hash1(as_uint(x)); break;
    case 2: h = jenkins_hash2(as_uint(x), as_uint(y)); break;
    case 3: h = jenkins_hash3(as_uint(x), as_uint(y), as_uint(z)); break;
    default: h = jenkins_hash4(as_uint(x), as_uint(y), as_uint(z), as_uint(w)); break;
    }
    return (float)h * (1.0f / 4294967296.0f);
}

/* Cycles' White Noise Texture of `dimensions` (1: w; 2: v.xy; 3: v; 4: (v, w)): the value is
 * the hash of those floats, the color (hash(k), hash(k, 1), hash(k, 2)) with one more
 * coordinate appended (4D: hash of (z, x, w, y) and of (w, z, y, x)), as Cycles'
 * hash_float*_to_float3. */
inline float3 white_noise(int dimensions, bool color, float3 v, float w) {
    switch (dimensions) {
    case 1: {
        float value = hash_floats(1, w, 0.0f, 0.0f, 0.0f);
        if (!color) return (float3)(value);
        return (float3)(value, hash_floats(2, w, 1.0f, 0.0f, 0.0f),
                        hash_floats(2, w, 2.0f, 0.0f, 0.0f));
    }
    case 2: {
        float value = hash_floats(2, v.x, v.y, 0.0f, 0.0f);
        if (!color) return (float3)(value);
        return (float3)(value, hash_floats(3, v.x, v.y, 1.0f, 0.0f),
                        hash_floats(3, v.x, v.y, 2.0f, 0.0f));
    }
    case 3: {
        float value = hash_floats(3, v.x, v.y, v.z, 0.0f);
        if (!color) return (float3)(value);
        return (float3)(value, hash_floats(4, v.x, v.y, v.z, 1.0f),
                        hash_floats(4, v.x, v.y, v.z, 2.0f));
    }
    default: {
        float value = hash_floats(4, v.x, v.y, v.z, w);
        if (!color) return (float3)(value);
        return (float3)(value, hash_floats(4, v.z, v.x, w, v.y), hash_floats(4, w, v.z, v.y, v.x));
    }
    }
}

/* Cycles' Wave Texture at p (the vector times scale), nudged as the checker is: bands n = 20
 * p.x (y, z; diagonal 10 (x + y + z)), rings n = 20 |p| with the direction's axis left out
 * (spherical: all of p); n += phase, and with a distortion d, n += d (2 fbm(detail scale p) -
 * 1) (Cycles' normalized fBm above, lacunarity 2, detail clamped to [0, 15] as Blender's
 * socket is); sine 1/2 + sin(n - pi/2) / 2, saw frac(n / 2 pi), triangle 2 |n / 2 pi -
 * floor(n / 2 pi + 1/2)|. */
inline float wave_texture(int mode, float3 p, float distortion, float detail, float dscale,
                          float droughness, float phase) {
    p = (p + 0.000001f) * 0.999999f;
    int direction = (mode >> 1) & 3;
    float n;
    if ((mode & 1) == TEX_WAVE_BANDS) {
        n = direction == TEX_WAVE_X   ? 20.0f * p.x
            : direction == TEX_WAVE_Y ? 20.0f * p.y
            : direction == TEX_WAVE_Z ? 20.0f * p.z
                                      : 10.0f * (p.x + p.y + p.z);
    } else {
        float3 r = p;
        if (direction == TEX_WAVE_X) r.x = 0.0f;
        if (direction == TEX_WAVE_Y) r.y = 0.0f;
        if (direction == TEX_WAVE_Z) r.z = 0.0f;
        n = 20.0f * length(r);
    }
    n += phase;
    if (distortion != 0.0f) {
        float f = noise_fbm(3, (float4)(p * dscale, 0.0f), clamp(detail, 0.0f, 15.0f), droughness,
                            2.0f, true);
        n += distortion * (2.0f * f - 1.0f);
    }
    int profile = mode >> 3;
    if (profile == TEX_WAVE_SINE) return 0.5f + 0.5f * sin(n - M_PI_2_F);
    n *= 0.5f * M_1_PI_F;
    if (profile == TEX_WAVE_SAW) return n - floor(n);
    return 2.0f * fabs(n - floor(n + 0.5f));
}

/* Cycles' integer noise of a brick's number: n = (n + 1013) & 0x7fffffff, n ^= n >> 13, then
 * (n (n^2 60493 + 19990303) + 1376312589) & 0x7fffffff over 2^31. */
inline float brick_noise(uint n) {
    n = (n + 1013u) & 0x7fffffffu;
    n = (n >> 13) ^ n;
    uint m = (n * (n * n * 60493u + 19990303u) + 1376312589u) & 0x7fffffffu;
    return 0.5f * ((float)m / 1073741824.0f);
}

/* Cycles' Brick Texture at p (the vector times scale): (tint, mortar). Row r = floor(y / row
 * height); where r mod squash frequency is 0 the brick width is times squash, where r mod
 * offset frequency is 0 the row shifts by width times offset; brick b = floor((x + shift) /
 * width); tint = clamp(noise((r << 16) + (b & 0xffff)) + bias, 0, 1); with dist the distance to
 * the brick's nearest edge, mortar 0 where dist >= mortar size, else 1 where the smoothness is
 * 0, else smoothstep((1 - dist / size) / smoothness). */
inline float2 brick_texture(float3 p, float mortar_size, float mortar_smooth, float bias,
                            float brick_width, float row_height, __global const float* q) {
    int row = (int)floor(p.y / row_height);
    float offset_amount = q[0], squash_amount = q[2];
    int offset_frequency = (int)q[1], squash_frequency = (int)q[3];
    float shift = 0.0f;
    brick_width *= (row % squash_frequency) ? 1.0f : squash_amount;
    shift = (row % offset_frequency) ? 0.0f : brick_width * offset_amount;
    int brick = (int)floor((p.x + shift) / brick_width);
    float x = (p.x + shift) - brick_width * (float)brick;
    float y = p.y - row_height * (float)row;
    float tint = clamp(brick_noise(((uint)row << 16) + (uint)(brick & 0xFFFF)) + bias, 0.0f, 1.0f);
    float dist = fmin(fmin(x, y), fmin(brick_width - x, row_height - y));
    float mortar;
    if (dist >= mortar_size) {
        mortar = 0.0f;
    } else if (mortar_smooth == 0.0f) {
        mortar = 1.0f;
    } else {
        float t = clamp((1.0f - dist / mortar_size) / mortar_smooth, 0.0f, 1.0f);
        mortar = t * t * (3.0f - 2.0f * t);
    }
    return (float2)(tint, mortar);
}

/* Cycles' rgb_to_hsv and rgb_to_hsl (hue in [0, 1)). */
inline float3 texture_rgb_to_hsv(float3 c) {
    float cmax = fmax(c.x, fmax(c.y, c.z)), cmin = fmin(c.x, fmin(c.y, c.z));
    float delta = cmax - cmin;
    float s = cmax != 0.0f ? delta / cmax : 0.0f, h = 0.0f;
    if (s != 0.0f) {
        float3 d = (cmax - c) / delta;
        h = c.x == cmax ? d.z - d.y : (c.y == cmax ? 2.0f + d.x - d.z : 4.0f + d.y - d.x);
        h /= 6.0f;
        if (h < 0.0f) h += 1.0f;
    }
    return (float3)(h, s, cmax);
}
/* Cycles' hsv_to_rgb: the hue's sixth of the circle i = floor(6 h) (h = 1 as 0) picks the
 * order of v, p = v (1 - s), q = v (1 - s f), t = v (1 - s (1 - f)), f = 6 h - i. */
inline float3 texture_hsv_to_rgb(float3 hsv) {
    float h = hsv.x, s = hsv.y, v = hsv.z;
    if (s == 0.0f) return (float3)(v);
    if (h == 1.0f) h = 0.0f;
    h *= 6.0f;
    float i = floor(h), f = h - i;
    float p = v * (1.0f - s), q = v * (1.0f - s * f), u = v * (1.0f - s * (1.0f - f));
    if (i == 0.0f) return (float3)(v, u, p);
    if (i == 1.0f) return (float3)(q, v, p);
    if (i == 2.0f) return (float3)(p, v, u);
    if (i == 3.0f) return (float3)(p, q, v);
    if (i == 4.0f) return (float3)(u, p, v);
    return (float3)(v, p, q);
}

/* Blender's HSV blends (Cycles' svm_mix_hue, _sat, _val, _color), interp(x, y) = x + t (y -
 * x): hue a with b's hue where b has a saturation, interp(a, that); saturation a's saturation
 * lerped toward b's where a has one; value a's value lerped toward b's; color a with b's hue
 * and saturation where b has a saturation, interp(a, that). */
inline float3 texture_mix_hsv(int blend, float t, float3 a, float3 b) {
    float3 hsv_a = texture_rgb_to_hsv(a), hsv_b = texture_rgb_to_hsv(b);
    switch (blend) {
    case TEX_BLEND_SATURATION:
        if (hsv_a.y == 0.0f) return a;
        hsv_a.y = (1.0f - t) * hsv_a.y + t * hsv_b.y;
        return texture_hsv_to_rgb(hsv_a);
    case TEX_BLEND_VALUE:
        hsv_a.z = (1.0f - t) * hsv_a.z + t * hsv_b.z;
        return texture_hsv_to_rgb(hsv_a);
    default: /* hue, color */
        if (hsv_b.y == 0.0f) return a;
        hsv_a.x = hsv_b.x;
        if (blend == TEX_BLEND_COLOR) hsv_a.y = hsv_b.y;
        return a + t * (texture_hsv_to_rgb(hsv_a) - a);
    }
}

inline float3 texture_rgb_to_hsl(float3 c) {
    float cmax = fmax(c.x, fmax(c.y, c.z)), cmin = fmin(c.x, fmin(c.y, c.z));
    float l = fmin(1.0f, 0.5f * (cmax + cmin)), h = 0.0f, s = 0.0f;
    if (cmax != cmin) {
        float delta = cmax - cmin;
        s = l > 0.5f ? delta / (2.0f - cmax - cmin) : delta / (cmax + cmin);
        if (cmax == c.x) h = (c.y - c.z) / delta + (c.y < c.z ? 6.0f : 0.0f);
        else if (cmax == c.y) h = (c.z - c.x) / delta + 2.0f;
        else h = (c.x - c.y) / delta + 4.0f;
    }
    return (float3)(h / 6.0f, s, l);
}

/* Separate Color / XYZ: one component of c, after the mode's conversion. */
inline float texture_separate(int mode, float3 c) {
    int conversion = mode >> 2;
    if (conversion == TEX_SEPARATE_HSV) c = texture_rgb_to_hsv(c);
    if (conversion == TEX_SEPARATE_HSL) c = texture_rgb_to_hsl(c);
    int k = mode & 3;
    return k == 0 ? c.x : (k == 1 ? c.y : c.z);
}

/* ---- voronoi, fractal noise types, blackbody, wavelength (phase 4) ----------------------- */
/* Each is compiled only where the scene has one (HAS_TEX_VORONOI, HAS_TEX_FRACTAL_NOISE,
 * HAS_TEX_BLACKBODY, HAS_TEX_WAVELENGTH: pyrt/textures.py TextureTable.kernel_flags). */

#ifdef HAS_TEX_VORONOI
/* One octave of the Voronoi Texture: its distance, color and position (1D: in w). */
typedef struct {
    float distance;
    float3 color;
    float4 position;
} VoronoiOctave;

/* The node's parameters after Cycles' clamps: detail in [0, 15], roughness and randomness in
 * [0, 1], smoothness halved into [0, 1/2]. */
typedef struct {
    int dims, feature, metric;
    bool normalize;
    float detail, roughness, lacunarity, smoothness, exponent, randomness, max_distance;
} VoronoiParams;

/* Cycles' PCG hashes of integer cells (hash_pcg2d_i, hash_pcg3d_i, hash_pcg4d_i; Jarzynski and
 * Olano's PCG on signed integers) in wrapping uint arithmetic with arithmetic right shifts,
 * each component & 0x7fffffff times 1 / (float)0x7fffffff = 2^-31; unused components 0. */
inline uint pcg_shift(uint v) { return v ^ as_uint(as_int(v) >> 16); }
inline float4 voronoi_pcg(int dims, int4 cell) {
    uint4 v = as_uint4(cell) * 1664525u + 1013904223u;
    if (dims == 2) {
        v.x += v.y * 1664525u;
        v.y += v.x * 1664525u;
        v.x = pcg_shift(v.x);
        v.y = pcg_shift(v.y);
        v.x += v.y * 1664525u;
        v.y += v.x * 1664525u;
        v.z = v.w = 0u;
    } else if (dims == 3) {
        for (int round = 0; round < 2; ++round) {
            if (round) v = (uint4)(pcg_shift(v.x), pcg_shift(v.y), pcg_shift(v.z), 0u);
            v.x += v.y * v.z;
            v.y += v.z * v.x;
            v.z += v.x * v.y;
        }
        v.w = 0u;
    } else {
        for (int round = 0; round < 2; ++round) {
            if (round) v = (uint4)(pcg_shift(v.x), pcg_shift(v.y), pcg_shift(v.z), pcg_shift(v.w));
            v.x += v.y * v.w;
            v.y += v.z * v.x;
            v.z += v.x * v.y;
            v.w += v.y * v.z;
        }
    }
    return convert_float4(as_int4(v & 0x7fffffffu)) * (1.0f / 2147483648.0f);
}

/* A cell's color: Cycles' hash_int3_to_float3 of (x, y, 0) in 2D, of (x, y, z) in 3D, the
 * first three components of hash_int4_to_float4 in 4D. */
inline float3 voronoi_cell_color(int dims, int4 cell) {
    if (dims == 2) cell.z = 0;
    return voronoi_pcg(dims == 2 ? 3 : dims, cell).xyz;
}

/* The metric of d = a - b over the first `dims` components (the others are 0): euclidean
 * |d| (squared for a bound), manhattan sum |d_i|, chebychev max |d_i|, minkowski (sum
 * |d_i|^e)^(1/e) (without the root for a bound: the same order of distances). Sums pairwise
 * ((x + y) + (z + w)), as Cycles' SSE dot products. */
inline float voronoi_metric(const VoronoiParams* v, float4 d, bool bound) {
    d = fabs(d);
    switch (v->metric) {
    case TEX_VORONOI_MANHATTAN: return (d.x + d.y) + (d.z + d.w);
    case TEX_VORONOI_CHEBYCHEV: return fmax(fmax(d.x, d.y), fmax(d.z, d.w));
    case TEX_VORONOI_MINKOWSKI: {
        float e = v->exponent;
        float z = v->dims > 2 ? pow(d.z, e) : 0.0f, w = v->dims > 3 ? pow(d.w, e) : 0.0f;
        float s = (pow(d.x, e) + pow(d.y, e)) + (z + w);
        return bound ? s : pow(s, 1.0f / e);
    }
    default: {
        float s = (d.x * d.x + d.y * d.y) + (d.z * d.z + d.w * d.w);
        return bound ? s : sqrt(s);
    }
    }
}
inline float voronoi_dot(float4 a, float4 b) {
    return (a.x * b.x + a.y * b.y) + (a.z * b.z + a.w * b.w);
}

/* Cycles' smoothstep(0, 1, x): (3 - 2 t) t^2 of t = x clamped to [0, 1]. */
inline float voronoi_smoothstep(float x) {
    if (x < 0.0f) return 0.0f;
    if (x >= 1.0f) return 1.0f;
    return (3.0f - 2.0f * x) * (x * x);
}

/* The feature point of the cell at `offset` from the cell of the point: offset + hash *
 * randomness (1D: in w, hashed as Cycles' hash_float_to_float of the cell's float). */
inline float4 voronoi_point(const VoronoiParams* v, int4 cell, int4 offset) {
    if (v->dims == 1) {
        float c = (float)cell.w + (float)offset.w;
        float h = hash_floats(1, c, 0.0f, 0.0f, 0.0f);
        return (float4)(0.0f, 0.0f, 0.0f, (float)offset.w + h * v->randomness);
    }
    return convert_float4(offset) + voronoi_pcg(v->dims, cell + offset) * v->randomness;
}
inline float3 voronoi_color(const VoronoiParams* v, int4 cell) {
    if (v->dims == 1) return white_noise(1, true, (float3)(0.0f), (float)cell.w);
    return voronoi_cell_color(v->dims, cell);
}
inline float voronoi_distance(const VoronoiParams* v, float4 a, float4 b) {
    return v->dims == 1 ? fabs(b.w - a.w) : voronoi_metric(v, a - b, false);
}

/* The cells around the point's cell, in Cycles' order (the last axis outermost): offsets
 * (oi, oj, ok, ou) in [-r, r] along the used axes (1D: w alone), 0 along the others. */
inline int4 voronoi_extent(const VoronoiParams* v, int r) {
    switch (v->dims) {
    case 1: return (int4)(0, 0, 0, r);
    case 2: return (int4)(r, r, 0, 0);
    case 3: return (int4)(r, r, r, 0);
    default: return (int4)(r);
    }
}
#define VORONOI_CELLS(e)                                                                      \
    for (int ou = -(e).w; ou <= (e).w; ++ou)                                                 \
        for (int ok = -(e).z; ok <= (e).z; ++ok)                                             \
            for (int oj = -(e).y; oj <= (e).y; ++oj)                                         \
                for (int oi = -(e).x; oi <= (e).x; ++oi)

/* Cycles' mix(a, b, t) = a + t (b - a). */
inline float vmix(float a, float b, float t) { return a + t * (b - a); }
inline float3 vmix3(float3 a, float3 b, float t) { return a + t * (b - a); }
inline float4 vmix4(float4 a, float4 b, float t) { return a + t * (b - a); }

/* Cycles' voronoi_f1: the nearest feature point of the 3^d cells around p (the bound metric
 * picks it, the metric measures it), its cell's color and its position. */
inline VoronoiOctave voronoi_f1(const VoronoiParams* v, float4 coord) {
    float4 cellf = floor(coord), inner = coord - cellf;
    int4 cell = convert_int4(cellf), extent = voronoi_extent(v, 1);
    float best = FLT_MAX;
    int4 target = (int4)(0);
    float4 target_point = (float4)(0.0f);
    VORONOI_CELLS(extent) {
        int4 offset = (int4)(oi, oj, ok, ou);
        float4 point = voronoi_point(v, cell, offset);
        float d = v->dims == 1 ? fabs(inner.w - point.w) : voronoi_metric(v, point - inner, true);
        if (d < best) {
            target = offset;
            best = d;
            target_point = point;
        }
    }
    VoronoiOctave o;
    o.distance = voronoi_distance(v, target_point, inner);
    o.color = voronoi_color(v, cell + target);
    o.position = target_point + cellf;
    return o;
}

/* Cycles' voronoi_smooth_f1 over the 5^d cells: distance, color and position blended point
 * by point with h = smoothstep(1/2 + (previous - d) / (2 s)) (1 for the first), each less
 * a correction s h (1 - h) (divided by 1 + 3 s for color and position). */
inline VoronoiOctave voronoi_smooth_f1(const VoronoiParams* v, float4 coord) {
    float4 cellf = floor(coord), inner = coord - cellf;
    int4 cell = convert_int4(cellf), extent = voronoi_extent(v, 2);
    /* the axes the correction applies to (Cycles' positions have d components) */
    float4 used = v->dims == 1 ? (float4)(0.0f, 0.0f, 0.0f, 1.0f)
                               : (float4)(1.0f, 1.0f, v->dims > 2 ? 1.0f : 0.0f,
                                          v->dims > 3 ? 1.0f : 0.0f);
    float s = v->smoothness, distance = 0.0f, h = -1.0f;
    float3 color = (float3)(0.0f);
    float4 position = (float4)(0.0f);
    VORONOI_CELLS(extent) {
        int4 offset = (int4)(oi, oj, ok, ou);
        float4 point = voronoi_point(v, cell, offset);
        float d = voronoi_distance(v, point, inner);
        h = h == -1.0f ? 1.0f : voronoi_smoothstep(0.5f + 0.5f * (distance - d) / s);
        float correction = s * h * (1.0f - h);
        distance = vmix(distance, d, h) - correction;
        correction /= 1.0f + 3.0f * s;
        color = vmix3(color, voronoi_color(v, cell + offset), h) - correction;
        position = vmix4(position, point, h) - correction * used;
    }
    VoronoiOctave o;
    o.distance = distance;
    o.color = color;
    o.position = cellf + position;
    return o;
}

/* Cycles' voronoi_f2: the second nearest feature point of the 3^d cells. */
inline VoronoiOctave voronoi_f2(const VoronoiParams* v, float4 coord) {
    float4 cellf = floor(coord), inner = coord - cellf;
    int4 cell = convert_int4(cellf), extent = voronoi_extent(v, 1);
    float d1 = FLT_MAX, d2 = FLT_MAX;
    int4 offset1 = (int4)(0), offset2 = (int4)(0);
    float4 point1 = (float4)(0.0f), point2 = (float4)(0.0f);
    VORONOI_CELLS(extent) {
        int4 offset = (int4)(oi, oj, ok, ou);
        float4 point = voronoi_point(v, cell, offset);
        float d = voronoi_distance(v, point, inner);
        if (d < d1) {
            d2 = d1;
            d1 = d;
            offset2 = offset1;
            offset1 = offset;
            point2 = point1;
            point1 = point;
        } else if (d < d2) {
            d2 = d;
            offset2 = offset;
            point2 = point;
        }
    }
    VoronoiOctave o;
    o.distance = d2;
    o.color = voronoi_color(v, cell + offset2);
    o.position = point2 + cellf;
    return o;
}

/* Cycles' voronoi_distance_to_edge: with c the vector to the nearest point (by squared
 * euclidean distance), the least dot((c + q) / 2, normalize(q - c)) over the other points'
 * vectors q with |q - c|^2 > 1e-4. 1D: the distance to the nearer midpoint between the cell's
 * point and its neighbours'. */
inline float voronoi_distance_to_edge(const VoronoiParams* v, float4 coord) {
    float4 cellf = floor(coord), inner = coord - cellf;
    int4 cell = convert_int4(cellf), extent = voronoi_extent(v, 1);
    if (v->dims == 1) {
        float mid = voronoi_point(v, cell, (int4)(0)).w;
        float left = voronoi_point(v, cell, (int4)(0, 0, 0, -1)).w;
        float right = voronoi_point(v, cell, (int4)(0, 0, 0, 1)).w;
        return fmin(fabs((mid + left) / 2.0f - inner.w), fabs((mid + right) / 2.0f - inner.w));
    }
    float4 closest = (float4)(0.0f);
    float best = FLT_MAX;
    VORONOI_CELLS(extent) {
        int4 offset = (int4)(oi, oj, ok, ou);
        float4 q = voronoi_point(v, cell, offset) - inner;
        float d = voronoi_dot(q, q);
        if (d < best) {
            best = d;
            closest = q;
        }
    }
    best = FLT_MAX;
    VORONOI_CELLS(extent) {
        int4 offset = (int4)(oi, oj, ok, ou);
        float4 q = voronoi_point(v, cell, offset) - inner;
        float4 perpendicular = q - closest;
        float len2 = voronoi_dot(perpendicular, perpendicular);
        if (len2 > 0.0001f) {
            best = fmin(best, voronoi_dot((closest + q) / 2.0f, perpendicular / sqrt(len2)));
        }
    }
    return best;
}

/* Cycles' voronoi_n_sphere_radius: half the euclidean distance from the nearest feature point
 * to the point nearest to it among the 3^d cells around the nearest point's cell. */
inline float voronoi_n_sphere_radius(const VoronoiParams* v, float4 coord) {
    float4 cellf = floor(coord), inner = coord - cellf;
    int4 cell = convert_int4(cellf), extent = voronoi_extent(v, 1);
    float4 closest = (float4)(0.0f);
    int4 closest_offset = (int4)(0);
    float best = FLT_MAX;
    VORONOI_CELLS(extent) {
        int4 offset = (int4)(oi, oj, ok, ou);
        float4 point = voronoi_point(v, cell, offset);
        float4 d = point - inner;
        float d2 = v->dims == 1 ? fabs(d.w) : voronoi_dot(d, d);
        if (d2 < best) {
            best = d2;
            closest = point;
            closest_offset = offset;
        }
    }
    best = FLT_MAX;
    float4 nearest = (float4)(0.0f);
    VORONOI_CELLS(extent) {
        int4 offset = (int4)(oi, oj, ok, ou);
        if (offset.x == 0 && offset.y == 0 && offset.z == 0 && offset.w == 0) continue;
        float4 point = voronoi_point(v, cell, offset + closest_offset);
        float4 d = closest - point;
        float d2 = v->dims == 1 ? fabs(d.w) : voronoi_dot(d, d);
        if (d2 < best) {
            best = d2;
            nearest = point;
        }
    }
    float4 d = nearest - closest;
    return (v->dims == 1 ? fabs(d.w) : sqrt(voronoi_dot(d, d))) / 2.0f;
}

/* One octave of feature F1, F2 or smooth F1 (smooth F1 with smoothness 0 is F1). */
inline VoronoiOctave voronoi_octave(const VoronoiParams* v, float4 coord) {
    if (v->feature == TEX_VORONOI_F2) return voronoi_f2(v, coord);
    if (v->feature == TEX_VORONOI_SMOOTH_F1 && v->smoothness != 0.0f) {
        return voronoi_smooth_f1(v, coord);
    }
    return voronoi_f1(v, coord);
}

/* Cycles' fractal Voronoi (Blender 4.0+): octaves i = 0..ceil(detail) at lacunarity^i times
 * the coordinates, amplitudes roughness^i: distances and colors summed, positions (over the
 * octave's scale) blended in by the amplitude; the octave past floor(detail) blended in by
 * frac(detail); one octave where detail or roughness is 0. Normalized: the distance over the
 * sum of amplitudes times the largest distance of the metric, the color over the sum. The
 * position over the node's scale. */
inline VoronoiOctave fractal_voronoi(const VoronoiParams* v, float4 coord, float node_scale) {
    float amplitude = 1.0f, max_amplitude = 0.0f, scale = 1.0f;
    VoronoiOctave out;
    out.distance = 0.0f;
    out.color = (float3)(0.0f);
    out.position = (float4)(0.0f);
    bool single = v->detail == 0.0f || v->roughness == 0.0f;
    for (int i = 0; i <= ceil(v->detail); ++i) {
        VoronoiOctave o = voronoi_octave(v, coord * scale);
        if (single) {
            max_amplitude = 1.0f;
            out = o;
            break;
        }
        if (i <= v->detail) {
            max_amplitude += amplitude;
            out.distance += o.distance * amplitude;
            out.color += o.color * amplitude;
            out.position = vmix4(out.position, o.position / scale, amplitude);
            scale *= v->lacunarity;
            amplitude *= v->roughness;
        } else {
            float rest = v->detail - floor(v->detail);
            if (rest != 0.0f) {
                max_amplitude = vmix(max_amplitude, max_amplitude + amplitude, rest);
                out.distance = vmix(out.distance, out.distance + o.distance * amplitude, rest);
                out.color = vmix3(out.color, out.color + o.color * amplitude, rest);
                float4 position = vmix4(out.position, o.position / scale, amplitude);
                out.position = vmix4(out.position, position, rest);
            }
        }
    }
    if (v->normalize) {
        out.distance /= max_amplitude * v->max_distance;
        out.color /= max_amplitude;
    }
    out.position = node_scale != 0.0f ? out.position / node_scale : (float4)(0.0f);
    return out;
}

/* Cycles' fractal distance to edge: the least of the octaves' distances over their scales,
 * each taken in by its amplitude (mix(d, min(d, d_i / scale), amplitude)), normalized by
 * the same blend of (1 + randomness) / 2 over the scales. */
inline float fractal_voronoi_edge(const VoronoiParams* v, float4 coord) {
    float amplitude = 1.0f, max_amplitude = v->max_distance, scale = 1.0f, distance = 8.0f;
    bool single = v->detail == 0.0f || v->roughness == 0.0f;
    for (int i = 0; i <= ceil(v->detail); ++i) {
        float d = voronoi_distance_to_edge(v, coord * scale);
        if (single) {
            distance = d;
            break;
        }
        if (i <= v->detail) {
            max_amplitude = vmix(max_amplitude, v->max_distance / scale, amplitude);
            distance = vmix(distance, fmin(distance, d / scale), amplitude);
            scale *= v->lacunarity;
            amplitude *= v->roughness;
        } else {
            float rest = v->detail - floor(v->detail);
            if (rest != 0.0f) {
                float lerp_amplitude = vmix(max_amplitude, v->max_distance / scale, amplitude);
                max_amplitude = vmix(max_amplitude, lerp_amplitude, rest);
                float lerp_distance = vmix(distance, fmin(distance, d / scale), amplitude);
                distance = vmix(distance, fmin(distance, lerp_distance), rest);
            }
        }
    }
    return v->normalize ? distance / max_amplitude : distance;
}

/* Cycles' Voronoi Texture (svm_node_tex_voronoi) of the vector v and w, both times scale:
 * 1D takes w, 2D v.xy, 3D v, 4D (v, w). The output (mode >> 8) is the distance, the color,
 * the position (x, y, z), its w, or the n-sphere radius. */
inline float3 voronoi_texture(int mode, float3 p, float w, float scale, float detail,
                              float roughness, float lacunarity, float smoothness, float exponent,
                              float randomness) {
    VoronoiParams v;
    v.dims = mode & 7;
    v.feature = (mode >> 3) & 7;
    v.metric = (mode >> 6) & 3;
    v.normalize = (mode & TEX_VORONOI_NORMALIZE) != 0;
    v.detail = clamp(detail, 0.0f, 15.0f);
    v.roughness = clamp(roughness, 0.0f, 1.0f);
    v.lacunarity = lacunarity;
    v.smoothness = clamp(smoothness / 2.0f, 0.0f, 0.5f);
    v.exponent = exponent;
    v.randomness = clamp(randomness, 0.0f, 1.0f);
    p *= scale;
    w *= scale;
    float4 coord = v.dims == 1 ? (float4)(0.0f, 0.0f, 0.0f, w)
                               : (float4)(p.x, p.y, v.dims > 2 ? p.z : 0.0f, v.dims > 3 ? w : 0.0f);
    float m = 0.5f + 0.5f * v.randomness;
    if (v.feature == TEX_VORONOI_EDGE) {
        v.max_distance = m;
        return (float3)(fractal_voronoi_edge(&v, coord));
    }
    if (v.feature == TEX_VORONOI_RADIUS) return (float3)(voronoi_n_sphere_radius(&v, coord));
    float4 corner = v.dims == 1 ? (float4)(0.0f)
                                : (float4)(m, m, v.dims > 2 ? m : 0.0f, v.dims > 3 ? m : 0.0f);
    v.max_distance = (v.dims == 1 ? m : voronoi_metric(&v, corner, false)) *
                     (v.feature == TEX_VORONOI_F2 ? 2.0f : 1.0f);
    VoronoiOctave o = fractal_voronoi(&v, coord, scale);
    switch ((mode >> 8) & 7) {
    case TEX_VORONOI_OUT_COLOR: return o.color;
    case TEX_VORONOI_OUT_POSITION: return o.position.xyz;
    case TEX_VORONOI_OUT_W: return (float3)(o.position.w);
    default: return (float3)(o.distance);
    }
}
#endif /* HAS_TEX_VORONOI */

#ifdef HAS_TEX_FRACTAL_NOISE
/* Cycles' fractal noise types (kernel/svm/fractal_noise.h) in `dims` dimensions of snoise at p, lacunarity^i p,
 * ..., octaves i = 0..floor(detail) (the fractional rest of detail weighs one more, where
 * the type has it). Multifractal: the product of (roughness^i snoise + 1). */
inline float noise_multi_fractal(int dims, float4 p, float detail, float roughness, float lacunarity) {
    float value = 1.0f, pwr = 1.0f;
    for (int i = 0; i <= (int)detail; ++i) {
        value *= pwr * snoise_n(dims, p) + 1.0f;
        pwr *= roughness;
        p *= lacunarity;
    }
    float rest = detail - floor(detail);
    if (rest != 0.0f) value *= rest * pwr * snoise_n(dims, p) + 1.0f;
    return value;
}

/* Hetero terrain: v = offset + snoise(p), then v += (snoise + offset) roughness^i v. */
inline float noise_hetero_terrain(int dims, float4 p, float detail, float roughness, float lacunarity,
                                  float offset) {
    float pwr = roughness, value = offset + snoise_n(dims, p);
    p *= lacunarity;
    for (int i = 1; i <= (int)detail; ++i) {
        value += (snoise_n(dims, p) + offset) * pwr * value;
        pwr *= roughness;
        p *= lacunarity;
    }
    float rest = detail - floor(detail);
    if (rest != 0.0f) value += rest * ((snoise_n(dims, p) + offset) * pwr * value);
    return value;
}

/* Hybrid multifractal: the signals (snoise + offset) roughness^i summed with a weight that
 * starts at 1, is capped at 1 and is multiplied by gain times each signal; stops once the
 * weight is at most 0.001. */
inline float noise_hybrid_multi_fractal(int dims, float4 p, float detail, float roughness,
                                        float lacunarity, float offset, float gain) {
    float pwr = 1.0f, value = 0.0f, weight = 1.0f;
    for (int i = 0; (weight > 0.001f) && (i <= (int)detail); ++i) {
        weight = fmin(weight, 1.0f);
        float signal = (snoise_n(dims, p) + offset) * pwr;
        pwr *= roughness;
        value += weight * signal;
        weight *= gain * signal;
        p *= lacunarity;
    }
    float rest = detail - floor(detail);
    if (rest != 0.0f && weight > 0.001f) {
        weight = fmin(weight, 1.0f);
        value += rest * weight * ((snoise_n(dims, p) + offset) * pwr);
    }
    return value;
}

/* Ridged multifractal: signals (offset - |snoise|)^2, each after the first times the weight
 * clamp(gain times the previous signal, 0, 1), summed with amplitudes roughness^i (no
 * fractional octave). */
inline float noise_ridged_multi_fractal(int dims, float4 p, float detail, float roughness,
                                        float lacunarity, float offset, float gain) {
    float pwr = roughness, signal = offset - fabs(snoise_n(dims, p));
    signal *= signal;
    float value = signal;
    for (int i = 1; i <= (int)detail; ++i) {
        p *= lacunarity;
        float weight = clamp(signal * gain, 0.0f, 1.0f);
        signal = offset - fabs(snoise_n(dims, p));
        signal *= signal;
        signal *= weight;
        value += signal * pwr;
        pwr *= roughness;
    }
    return value;
}

/* Cycles' random_float_offset .. random_float4_offset in `dims` dimensions: 100 + 100 u per
 * component i, u = the hash of the seed (1D) or of (seed, i) as floats, times 2^-32; rounded
 * twice as Cycles' kernels round it (the product, then the sum: two statements, which the
 * compiler does not fuse into one multiply-add; a fused one is a float32 ulp off for some
 * seeds, which the octaves' lacunarity^i multiplies). Components past dims are unused. */
inline float4 fractal_noise_offset(int dims, float seed) {
    float4 u;
    if (dims == 1) {
        u = (float4)((float)jenkins_hash1(as_uint(seed)), 0.0f, 0.0f, 0.0f);
    } else {
        u = (float4)((float)jenkins_hash2(as_uint(seed), as_uint(0.0f)),
                     (float)jenkins_hash2(as_uint(seed), as_uint(1.0f)),
                     (float)jenkins_hash2(as_uint(seed), as_uint(2.0f)),
                     (float)jenkins_hash2(as_uint(seed), as_uint(3.0f)));
    }
    u *= 1.0f / 4294967296.0f;
    float4 t = u * 100.0f;
    return 100.0f + t;
}

inline float noise_select(int dims, int type, float4 p, float detail, float roughness,
                          float lacunarity, float offset, float gain, bool normalize) {
    switch (type) {
    case TEX_NOISE_MULTIFRACTAL: return noise_multi_fractal(dims, p, detail, roughness, lacunarity);
    case TEX_NOISE_RIDGED_MULTIFRACTAL:
        return noise_ridged_multi_fractal(dims, p, detail, roughness, lacunarity, offset, gain);
    case TEX_NOISE_HYBRID_MULTIFRACTAL:
        return noise_hybrid_multi_fractal(dims, p, detail, roughness, lacunarity, offset, gain);
    case TEX_NOISE_HETERO_TERRAIN:
        return noise_hetero_terrain(dims, p, detail, roughness, lacunarity, offset);
    default: return noise_fbm(dims, p, detail, roughness, lacunarity, normalize);
    }
}

/* Cycles' Noise Texture of any type in `dims` dimensions (mode >> TEX_FRACTAL_DIMENSIONS_SHIFT; svm_node_tex_noise,
 * noise_texture_1d .. _4d) at p (the coordinates times scale: 1D (w), 2D (x, y), 3D (x, y, z),
 * 4D (x, y, z, w)): detail clamped to [0, 15], roughness to >= 0 (lacunarity as given); a
 * distortion k moves component i by k snoise(p + offset(i)); the color is (value, value at
 * p + offset(dims), value at p + offset(dims + 1)). */
inline float3 fractal_noise_texture(int mode, float4 p, float detail, float roughness,
                                    float lacunarity, float offset, float gain, float distortion) {
    int type = mode & 7, dims = (mode >> TEX_FRACTAL_DIMENSIONS_SHIFT) & 7;
    bool normalize = (mode & TEX_FRACTAL_NORMALIZE) != 0;
    detail = clamp(detail, 0.0f, 15.0f);
    roughness = fmax(roughness, 0.0f);
    if (distortion != 0.0f) {
        float4 d = (float4)(0.0f);
        d.x = snoise_n(dims, p + fractal_noise_offset(dims, 0.0f));
        if (dims > 1) d.y = snoise_n(dims, p + fractal_noise_offset(dims, 1.0f));
        if (dims > 2) d.z = snoise_n(dims, p + fractal_noise_offset(dims, 2.0f));
        if (dims > 3) d.w = snoise_n(dims, p + fractal_noise_offset(dims, 3.0f));
        d *= distortion;
        p += d; /* rounded apart, as Cycles' */
    }
    float value = noise_select(dims, type, p, detail, roughness, lacunarity, offset, gain, normalize);
    if (!(mode & TEX_FRACTAL_COLOR)) return (float3)(value);
    float4 p1 = p + fractal_noise_offset(dims, (float)dims);
    float4 p2 = p + fractal_noise_offset(dims, (float)(dims + 1));
    return (float3)(
        value, noise_select(dims, type, p1, detail, roughness, lacunarity, offset, gain, normalize),
        noise_select(dims, type, p2, detail, roughness, lacunarity, offset, gain, normalize));
}
#endif /* HAS_TEX_FRACTAL_NOISE */

#ifdef HAS_TEX_WIREFRAME
/* Blender's Wireframe (Cycles' svm_wireframe, size in scene units): 1 where the point is
 * closer than size / 2 to the line of one of its triangle's edges (|e x (p - c)|^2 <
 * (size / 2)^2 |e|^2), else 0; 0 on the analytic shapes, which Cycles does not have. */
inline float wireframe(const SceneData* scene, const Surface* sf, float size) {
    int t = sf->primitive - scene->shape_count;
    if (sf->primitive < 0 || t < 0) return 0.0f;
    float3 c[3] = {triangle_corner(scene, t, 0), triangle_corner(scene, t, 1),
                   triangle_corner(scene, t, 2)};
    float half_width = 0.5f * size;
    for (int i = 0; i < 3; ++i) {
        float3 e = c[(i + 2) % 3] - c[i];
        float3 d = cross(e, sf->p - c[i]);
        if (dot(d, d) < half_width * half_width * dot(e, e)) return 1.0f;
    }
    return 0.0f;
}
#endif

#ifdef HAS_TEX_VERTEX_COLOR
/* Blender's Color Attribute node: the corner colors of the hit's triangle (image `image`: texel
 * 3 t + k is corner k of triangle t, pyrt/textures.py set_vertex_colors) weighted by the point's
 * barycentrics, found from the point (so that a bump map's offset points move them too); 0 on
 * the analytic shapes and where the scene has no triangle, as Cycles gives for a missing
 * attribute. */
inline float3 vertex_color(const SceneData* scene, const Surface* sf, int image) {
    int t = sf->primitive - scene->shape_count;
    if (sf->primitive < 0 || t < 0) return (float3)(0.0f);
    float3 p0 = triangle_corner(scene, t, 0);
    float3 e1 = triangle_corner(scene, t, 1) - p0, e2 = triangle_corner(scene, t, 2) - p0;
    float3 d = sf->p - p0, n = cross(e1, e2);
    float inv = 1.0f / dot(n, n);
    float b1 = dot(cross(d, e2), n) * inv, b2 = dot(cross(e1, d), n) * inv;
    __global const TextureImage* img = &scene->texture_images[image];
    return (1.0f - b1 - b2) * texel_fetch(scene, img, 3 * t).xyz +
           b1 * texel_fetch(scene, img, 3 * t + 1).xyz + b2 * texel_fetch(scene, img, 3 * t + 2).xyz;
}
#endif

#ifdef HAS_TEX_BLACKBODY
/* Cycles' Blackbody (svm_math_blackbody_color_rec709, the scene linear space being Rec. 709):
 * in 7 ranges of temperature from 800 K to 12000 K, r and g = a / t + b t + c and b = ((a t + b)
 * t + c) t + d with the coefficients of Cycles' kernel/tables.h (blackbody_table_r, _g, _b;
 * Apache-2.0, Blender Foundation); constant colors below 800 K and from 12000 K; clamped to
 * >= 0. */
__constant float blackbody_r[7][3] = {
    {1.61919106e+03f, -2.05010916e-03f, 5.02995757e+00f},
    {2.48845471e+03f, -1.11330907e-03f, 3.22621544e+00f},
    {3.34143193e+03f, -4.86551192e-04f, 1.76486769e+00f},
    {4.09461742e+03f, -1.27446582e-04f, 7.25731635e-01f},
    {4.67028036e+03f, 2.91258199e-05f, 1.26703442e-01f},
    {4.59509185e+03f, 2.87495649e-05f, 1.50345020e-01f},
    {3.78717450e+03f, 9.35907826e-06f, 3.99075871e-01f}};
__constant float blackbody_g[7][3] = {
    {-4.88999748e+02f, 6.04330754e-04f, -7.55807526e-02f},
    {-7.55994277e+02f, 3.16730098e-04f, 4.78306139e-01f},
    {-1.02363977e+03f, 1.20223470e-04f, 9.36662319e-01f},
    {-1.26571316e+03f, 4.87340896e-06f, 1.27054498e+00f},
    {-1.42529332e+03f, -4.01150431e-05f, 1.43972784e+00f},
    {-1.17554822e+03f, -2.16378048e-05f, 1.30408023e+00f},
    {-5.00799571e+02f, -4.59832026e-06f, 1.09098763e+00f}};
__constant float blackbody_b[7][4] = {
    {5.96945309e-11f, -4.85742887e-08f, -9.70622247e-05f, -4.07936148e-03f},
    {2.40430366e-11f, 5.55021075e-08f, -1.98503712e-04f, 2.89312858e-02f},
    {-1.40949732e-11f, 1.89878968e-07f, -3.56632824e-04f, 9.10767778e-02f},
    {-3.61460868e-11f, 2.84822009e-07f, -4.93211319e-04f, 1.56723440e-01f},
    {-1.97075738e-11f, 1.75359352e-07f, -2.50542825e-04f, -2.22783266e-02f},
    {-1.61997957e-13f, -1.64216008e-08f, 3.86216271e-04f, -7.38077418e-01f},
    {6.72650283e-13f, -2.73078809e-08f, 4.24098264e-04f, -7.52335691e-01f}};
inline float3 blackbody_color(float t) {
    float3 c;
    if (t >= 12000.0f) {
        c = (float3)(0.8262954810464208f, 0.9945080501520986f, 1.566307710274283f);
    } else if (t < 800.0f) {
        c = (float3)(5.413294490189271f, -0.20319390035873933f, -0.0822535242887164f);
    } else {
        int i = t >= 6365.0f ? 6 : t >= 3315.0f ? 5 : t >= 1902.0f ? 4 : t >= 1449.0f ? 3
              : t >= 1167.0f ? 2 : t >= 965.0f ? 1 : 0;
        __constant float* r = blackbody_r[i];
        __constant float* g = blackbody_g[i];
        __constant float* b = blackbody_b[i];
        float t_inv = 1.0f / t;
        c = (float3)(r[0] * t_inv + r[1] * t + r[2], g[0] * t_inv + g[1] * t + g[2],
                     ((b[0] * t + b[1]) * t + b[2]) * t + b[3]);
    }
    return fmax(c, 0.0f);
}
#endif /* HAS_TEX_BLACKBODY */

#ifdef HAS_TEX_WAVELENGTH
/* Cycles' Wavelength: the CIE 1931 color matching functions at lambda (nm), linear between
 * the 81 rows of the table (380 to 780 nm by 5, image `table`; i = (int)((lambda - 380) / 5)
 * truncates, so 375 to 380 nm extrapolates the first two rows, as Cycles' does), 0 outside
 * [380, 780); times the XYZ to scene linear matrix m, over 2.52, clamped to >= 0. */
inline float3 wavelength_color(const SceneData* scene, int table, __global const float* m,
                               float lambda) {
    float ii = (lambda - 380.0f) * (1.0f / 5.0f);
    int i = (int)ii;
    float3 xyz = (float3)(0.0f);
    if (i >= 0 && i < 80) {
        ii -= (float)i;
        __global const TextureImage* img = &scene->texture_images[table];
        float3 a = texel_fetch(scene, img, i).xyz, b = texel_fetch(scene, img, i + 1).xyz;
        xyz = a + ii * (b - a);
    }
    float3 rgb = (float3)((m[0] * xyz.x + m[1] * xyz.y) + m[2] * xyz.z,
                          (m[3] * xyz.x + m[4] * xyz.y) + m[5] * xyz.z,
                          (m[6] * xyz.x + m[7] * xyz.y) + m[8] * xyz.z);
    return fmax(rgb * (1.0f / 2.52f), 0.0f);
}
#endif /* HAS_TEX_WAVELENGTH */

/* ---- graphs ----------------------------------------------------------------------------- */

/* The value of the texture graph whose root node is `root`, at surface point sf. */
inline float3 texture_eval(const SceneData* scene, int root, const Surface* sf) {
    float3 stack[TEXTURE_STACK_SIZE];
    int top = 0; /* values on the stack */
    int first = root - scene->texture_nodes[root].size + 1;
    for (int i = first; i <= root; ++i) {
        __global const TextureNode* n = &scene->texture_nodes[i];
        __global const float* q = n->params;
        switch (n->type) {
        case TEX_CONSTANT: stack[top++] = (float3)(q[0], q[1], q[2]); break;
        case TEX_COORD: stack[top++] = texture_coordinate(scene, sf, n->mode); break;
        case TEX_MAPPING: { /* v' = A v + b, the 3x4 matrix row by row */
            float3 v = stack[top - 1];
            float3 out = (float3)(q[0] * v.x + q[1] * v.y + q[2] * v.z + q[3],
                                  q[4] * v.x + q[5] * v.y + q[6] * v.z + q[7],
                                  q[8] * v.x + q[9] * v.y + q[10] * v.z + q[11]);
            if (n->mode & TEX_MAPPING_NORMALIZE) {
                float len = length(out);
                out = len > 0.0f ? out / len : out;
            }
            stack[top - 1] = out;
            break;
        }
        case TEX_CHECKER: { /* inputs: vector, color1, color2 */
            top -= 2;
            stack[top - 1] = checker_first(stack[top - 1] * q[0]) ? stack[top] : stack[top + 1];
            break;
        }
        case TEX_MARBLE: { /* inputs: vector, veins, base */
            top -= 2;
            stack[top - 1] = marble(stack[top - 1], q[0], stack[top], stack[top + 1]);
            break;
        }
        case TEX_IMAGE: { /* input: vector */
            float3 v = stack[top - 1];
            float4 texel = image_lookup(scene, n->image, v.x, v.y, n->mode);
            stack[top - 1] = (n->mode & TEX_IMAGE_ALPHA) ? (float3)(texel.w) : texel.xyz;
            break;
        }
        case TEX_FRESNEL: stack[top++] = (float3)(texture_fresnel(sf, q[0])); break;
        case TEX_FACING: /* input: blend */
            stack[top - 1] = (float3)(texture_facing(sf, texture_value(stack[top - 1])));
            break;
        case TEX_MIX: { /* inputs: factor, a, b */
            top -= 2;
            float t = texture_value(stack[top - 1]);
            if (n->mode & TEX_MIX_CLAMP_FACTOR) t = clamp(t, 0.0f, 1.0f);
            float3 c = texture_mix(n->mode & TEX_MIX_BLEND_MASK, t, stack[top], stack[top + 1]);
            stack[top - 1] = (n->mode & TEX_MIX_CLAMP_RESULT) ? clamp(c, 0.0f, 1.0f) : c;
            break;
        }
        case TEX_CLAMP: { /* inputs: value, min, max; range: min and max swap if min > max */
            top -= 2;
            float lo = texture_value(stack[top]), hi = texture_value(stack[top + 1]);
            if ((n->mode & TEX_CLAMP_RANGE) && lo > hi) {
                float swap = lo;
                lo = hi;
                hi = swap;
            }
            stack[top - 1] = (float3)(fmin(fmax(texture_value(stack[top - 1]), lo), hi));
            break;
        }
        case TEX_NOISE: { /* inputs: vector, scale, detail, roughness, distortion */
            top -= 4;
            float3 p = stack[top - 1] * texture_value(stack[top]);
            stack[top - 1] = noise_texture(p, texture_value(stack[top + 1]),
                                           texture_value(stack[top + 2]),
                                           texture_value(stack[top + 3]), q[0], n->mode);
            break;
        }
        case TEX_GRADIENT: /* input: vector */
            stack[top - 1] = (float3)(gradient_texture(n->mode, stack[top - 1]));
            break;
        case TEX_RAMP: { /* input: factor; its elements in the n->image / 2 records before */
            int records = (n->image + 1) / 2;
            float4 c = color_ramp(n - records, n->image, n->mode & 3, texture_value(stack[top - 1]));
            stack[top - 1] = (n->mode & TEX_RAMP_ALPHA) ? (float3)(c.w) : c.xyz;
            break;
        }
        case TEX_RAMP_DATA: break; /* read by the ramp that follows */
        case TEX_MATH: { /* inputs: a (and b, c: n->image operands) */
            top -= n->image - 1;
            float a = texture_value(stack[top - 1]);
            float b = n->image > 1 ? texture_value(stack[top]) : 0.0f;
            float c = n->image > 2 ? texture_value(stack[top + 1]) : 0.0f;
            float r = texture_math(n->mode & TEX_MATH_OP_MASK, a, b, c);
            if (n->mode & TEX_MATH_CLAMP) r = fmin(fmax(r, 0.0f), 1.0f);
            stack[top - 1] = (float3)(r);
            break;
        }
        case TEX_WHITE_NOISE: /* inputs: vector, w */
            top -= 1;
            stack[top - 1] = white_noise(n->mode & 7, (n->mode & TEX_WHITE_NOISE_COLOR) != 0,
                                         stack[top - 1], texture_value(stack[top]));
            break;
        case TEX_WAVE: { /* inputs: vector, scale, distortion, detail, detail scale, detail
                            roughness, phase offset */
            top -= 6;
            float3 p = stack[top - 1] * texture_value(stack[top]);
            stack[top - 1] = (float3)(wave_texture(
                n->mode, p, texture_value(stack[top + 1]), texture_value(stack[top + 2]),
                texture_value(stack[top + 3]), texture_value(stack[top + 4]),
                texture_value(stack[top + 5])));
            break;
        }
        case TEX_BRICK: { /* inputs: vector, color1, color2, mortar, scale, mortar size, mortar
                             smooth, bias, brick width, row height */
            top -= 9;
            float3 p = stack[top - 1] * texture_value(stack[top + 3]);
            float2 f = brick_texture(p, texture_value(stack[top + 4]),
                                     texture_value(stack[top + 5]), texture_value(stack[top + 6]),
                                     texture_value(stack[top + 7]), texture_value(stack[top + 8]),
                                     q);
            float3 brick = stack[top];
            if (f.y != 1.0f) brick = (1.0f - f.x) * stack[top] + f.x * stack[top + 1];
            stack[top - 1] = (n->mode & TEX_BRICK_FAC) ? (float3)(f.y)
                                                       : brick * (1.0f - f.y) + stack[top + 2] * f.y;
            break;
        }
        case TEX_SEPARATE: /* input: the color or vector */
            stack[top - 1] = (float3)(texture_separate(n->mode, stack[top - 1]));
            break;
#ifdef HAS_TEX_VORONOI
        case TEX_VORONOI: { /* inputs: vector, w, scale, detail, roughness, lacunarity,
                               smoothness, exponent, randomness */
            top -= 8;
            stack[top - 1] = voronoi_texture(
                n->mode, stack[top - 1], texture_value(stack[top]), texture_value(stack[top + 1]),
                texture_value(stack[top + 2]), texture_value(stack[top + 3]),
                texture_value(stack[top + 4]), texture_value(stack[top + 5]),
                texture_value(stack[top + 6]), texture_value(stack[top + 7]));
            break;
        }
#endif
#ifdef HAS_TEX_FRACTAL_NOISE
        case TEX_FRACTAL_NOISE: { /* inputs: vector, w, scale, detail, roughness, lacunarity,
                                     offset, gain, distortion */
            top -= 8;
            float scale = texture_value(stack[top + 1]);
            float3 v = stack[top - 1] * scale; /* Cycles scales the vector and w apart */
            float w = texture_value(stack[top]) * scale;
            float4 p = ((n->mode >> TEX_FRACTAL_DIMENSIONS_SHIFT) & 7) == 1 ? (float4)(w, 0.0f, 0.0f, 0.0f) : (float4)(v, w);
            stack[top - 1] = fractal_noise_texture(
                n->mode, p, texture_value(stack[top + 2]), texture_value(stack[top + 3]),
                texture_value(stack[top + 4]), texture_value(stack[top + 5]),
                texture_value(stack[top + 6]), texture_value(stack[top + 7]));
            break;
        }
#endif
#ifdef HAS_TEX_LIGHT_PATH
        case TEX_LIGHT_PATH: {
            /* Cycles' svm_node_light_path: its ray depth counts a shadow ray's, a light
             * sample's and the background's evaluation one bounce further */
            bool hit = sf->evaluation == LP_EVAL_HIT;
            float v = n->mode == TEX_LIGHT_PATH_SHADOW ? (float)(sf->evaluation == LP_EVAL_SHADOW)
                      : n->mode == TEX_LIGHT_PATH_DEPTH ? (float)(sf->path_depth + (hit ? 0 : 1))
                      : n->mode == TEX_LIGHT_PATH_LENGTH ? sf->ray_length
                      : n->mode >= TEX_LIGHT_PATH_DIFFUSE_DEPTH
                          ? (float)((sf->path_counts >>
                                     (8 * (n->mode - TEX_LIGHT_PATH_DIFFUSE_DEPTH))) &
                                    255u)
                      : n->mode >= TEX_LIGHT_PATH_DIFFUSE
                          ? (float)((sf->ray_kind & RAY_KIND(n->mode)) != 0)
                          : (float)(sf->path_depth == 0 &&
                                    (hit || sf->evaluation == LP_EVAL_BACKGROUND));
            stack[top++] = (float3)(v);
            break;
        }
#endif
#ifdef HAS_TEX_WIREFRAME
        case TEX_WIREFRAME: /* input: size */
            stack[top - 1] = (float3)(wireframe(scene, sf, texture_value(stack[top - 1])));
            break;
#endif
#ifdef HAS_TEX_VERTEX_COLOR
        case TEX_VERTEX_COLOR:
            stack[top++] = vertex_color(scene, sf, n->image);
            break;
#endif
#ifdef HAS_TEX_BLACKBODY
        case TEX_BLACKBODY: /* input: temperature (K) */
            stack[top - 1] = blackbody_color(texture_value(stack[top - 1]));
            break;
#endif
#ifdef HAS_TEX_WAVELENGTH
        case TEX_WAVELENGTH: /* input: wavelength (nm) */
            stack[top - 1] = wavelength_color(scene, n->image, q, texture_value(stack[top - 1]));
            break;
#endif
        default: stack[top++] = (float3)(0.0f); break;
        }
    }
    return stack[0];
}

/* The color of material m at sf: its texture's value clamped to >= 0, else the constant. The
 * one evaluation of a color that a path vertex (textured_material) and a shadow ray passing a
 * transparent surface (kernels/mix.cl material_transparency) share. */
inline float3 material_color_at(const SceneData* scene, __global const Material* m,
                                const Surface* sf) {
    if (m->texture[TEXTURED_COLOR] < 0) return V3(m->color);
    return fmax(texture_eval(scene, m->texture[TEXTURED_COLOR], sf), 0.0f);
}

/* Material `index` with its textured fields replaced by their values at sf: colors clamped
 * to >= 0, a roughness r (the gray of its texture) clamped to [0, 1], which the microfacet
 * materials take as alpha = r^2 (Blender's), the others as it is, and an ior at least 1e-5
 * (Cycles' glass clamps it so). */
inline Material textured_material(const SceneData* scene, int index, const Surface* sf) {
    Material m = scene->materials[index];
    if (m.texture[TEXTURED_COLOR] >= 0) {
        float3 c = material_color_at(scene, &scene->materials[index], sf);
        m.color[0] = c.x;
        m.color[1] = c.y;
        m.color[2] = c.z;
    }
    if (m.texture[TEXTURED_COLOR2] >= 0) {
        float3 c = fmax(texture_eval(scene, m.texture[TEXTURED_COLOR2], sf), 0.0f);
        m.color2[0] = c.x;
        m.color2[1] = c.y;
        m.color2[2] = c.z;
    }
    if (m.texture[TEXTURED_ROUGHNESS] >= 0) {
        float r = clamp(texture_gray(texture_eval(scene, m.texture[TEXTURED_ROUGHNESS], sf)),
                        0.0f, 1.0f);
        if (m.type == MAT_ROUGH_CONDUCTOR || m.type == MAT_ROUGH_DIELECTRIC) {
            m.alpha_u = m.alpha_v = r * r;
        } else {
            m.roughness = r;
        }
    }
    /* the slot of a mix's factor is the dielectrics' ior (leaves have no factor) */
    if (m.texture[TEXTURED_IOR] >= 0) {
        m.ior = fmax(texture_value(texture_eval(scene, m.texture[TEXTURED_IOR], sf)), 1e-5f);
#ifdef HAS_MAT_THIN_DIELECTRIC
        /* index matched: no reflection, no bending, however rough (as the loader makes a
         * rough dielectric of ior 1); the microfacet refraction has no half vector there */
        if (m.type == MAT_ROUGH_DIELECTRIC && m.ior == 1.0f) m.type = MAT_THIN_DIELECTRIC;
#endif
    }
    return m;
}

/* The background radiance seen along direction dir by a ray of `depth` bounces, kind
 * `ray_kind` and bounce counts `counts` (the light path texture's): its texture evaluated
 * with dir as the position and normal (generated and object coordinates are dir too; uv (0,
 * 0)). */
inline float3 background_radiance(const SceneData* scene, float3 dir, int depth, int ray_kind,
                                  uint counts) {
    if (scene->background_texture < 0) return scene->background;
    Surface sf;
    sf.p = dir;
    sf.ng = dir;
    sf.ns = dir;
    sf.material = -1;
    sf.light = -1;
    sf.uv = (float2)(0.0f);
    sf.space = -1;
    sf.wo = dir; /* as Cycles' world shader: the viewer on the normal (facing 0) */
#if defined(HAS_TEX_WIREFRAME) || defined(HAS_TEX_VERTEX_COLOR)
    sf.primitive = -1;
#endif
#ifdef HAS_TEX_LIGHT_PATH
    sf.path_depth = depth; /* the escaping ray's */
    sf.evaluation = LP_EVAL_BACKGROUND;
    sf.ray_kind = ray_kind;
    sf.ray_length = 0.0f; /* as Cycles' background */
    sf.path_counts = counts;
#endif
    return fmax(texture_eval(scene, scene->background_texture, &sf), 0.0f);
}

#ifdef TEST_KERNELS /* tests/harness.py builds these; renders leave them out */
/* For tests: texture graph `root` at `count` surface points (p, ns, uv, space, wo). */
__kernel void texture_eval_batch(SCENE_ARGS, int root, int count, __global const float* p_in,
                                 __global const float* n_in, __global const float* uv_in,
                                 __global const int* space_in, __global const float* wo_in,
                                 __global float* out) {
    int i = get_global_id(0);
    if (i >= count) return;
    SCENE_INIT;
    Surface sf;
    sf.p = vload3(i, p_in);
    sf.ns = sf.ng = vload3(i, n_in);
    sf.uv = vload2(i, uv_in);
    sf.space = space_in[i];
    sf.wo = vload3(i, wo_in);
    sf.material = -1;
    sf.light = -1;
#if defined(HAS_TEX_WIREFRAME) || defined(HAS_TEX_VERTEX_COLOR)
    sf.primitive = -1;
#endif
#ifdef HAS_TEX_LIGHT_PATH
    sf.path_depth = 0;
    sf.evaluation = LP_EVAL_HIT;
    sf.ray_kind = 0;
    sf.ray_length = 0.0f;
    sf.path_counts = 0u;
#endif
    vstore3(texture_eval(&scene, root, &sf), i, out);
}
#endif

#else
/* Without textures the background is its color. */
inline float3 background_radiance(const SceneData* scene, float3 dir, int depth, int ray_kind,
                                  uint counts) {
    return scene->background;
}
#endif
