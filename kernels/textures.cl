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
 * -1: the background, whose sf.p is the ray's direction) object and generated are sf.p. */
inline float3 texture_coordinate(const SceneData* scene, const Surface* sf, int kind) {
    if (kind == COORD_WORLD) return sf->p;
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

/* Texel (i, j) (j = 0 the bottom row) of image `img` under the extension mode: repeat wraps
 * the indices, CLAMP (Blender's EXTEND) clamps them to the border, black (CLIP) is 0 outside. */
inline float4 image_texel(const SceneData* scene, __global const TextureImage* img, int i, int j,
                          int mode) {
    int w = img->width, h = img->height;
    if (mode & TEX_IMAGE_BLACK) {
        if (i < 0 || j < 0 || i >= w || j >= h) return (float4)(0.0f);
    } else if (mode & TEX_IMAGE_CLAMP) {
        i = clamp(i, 0, w - 1);
        j = clamp(j, 0, h - 1);
    } else {
        i %= w;
        j %= h;
        i += i < 0 ? w : 0;
        j += j < 0 ? h : 0;
    }
    return scene->texels[img->offset + j * w + i];
}

/* The image at (x, y) in [0, 1]^2 over the image (outside: the extension mode), as Cycles
 * samples: texel (i, j) covers [i / w, (i + 1) / w) x [j / h, (j + 1) / h); closest returns the
 * texel that contains the point, linear blends the four texels whose centres surround it. */
inline float4 image_lookup(const SceneData* scene, int image, float x, float y, int mode) {
    __global const TextureImage* img = &scene->texture_images[image];
    float fx = x * (float)img->width, fy = y * (float)img->height;
    if (!(mode & TEX_IMAGE_LINEAR)) {
        return image_texel(scene, img, (int)floor(fx), (int)floor(fy), mode);
    }
    fx -= 0.5f;
    fy -= 0.5f;
    float ix = floor(fx), iy = floor(fy);
    float tx = fx - ix, ty = fy - iy;
    int i = (int)ix, j = (int)iy;
    float4 bottom = mix(image_texel(scene, img, i, j, mode), image_texel(scene, img, i + 1, j, mode), tx);
    float4 top = mix(image_texel(scene, img, i, j + 1, mode),
                     image_texel(scene, img, i + 1, j + 1, mode), tx);
    return mix(bottom, top, ty);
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
        default: stack[top++] = (float3)(0.0f); break;
        }
    }
    return stack[0];
}

/* Material `index` with its textured fields replaced by their values at sf: colors clamped
 * to >= 0, a roughness r (the gray of its texture) clamped to [0, 1], which the microfacet
 * materials take as alpha = r^2 (Blender's), the others as it is. */
inline Material textured_material(const SceneData* scene, int index, const Surface* sf) {
    Material m = scene->materials[index];
    if (m.texture[TEXTURED_COLOR] >= 0) {
        float3 c = fmax(texture_eval(scene, m.texture[TEXTURED_COLOR], sf), 0.0f);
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
    return m;
}

/* The background radiance seen along direction dir: its texture evaluated with dir as the
 * position and normal (generated and object coordinates are dir too; uv (0, 0)). */
inline float3 background_radiance(const SceneData* scene, float3 dir) {
    if (scene->background_texture < 0) return scene->background;
    Surface sf;
    sf.p = dir;
    sf.ng = dir;
    sf.ns = dir;
    sf.material = -1;
    sf.light = -1;
    sf.uv = (float2)(0.0f);
    sf.space = -1;
    return fmax(texture_eval(scene, scene->background_texture, &sf), 0.0f);
}

#ifdef TEST_KERNELS /* tests/harness.py builds these; renders leave them out */
/* For tests: texture graph `root` at `count` surface points (p, ns, uv, space). */
__kernel void texture_eval_batch(SCENE_ARGS, int root, int count, __global const float* p_in,
                                 __global const float* n_in, __global const float* uv_in,
                                 __global const int* space_in, __global float* out) {
    int i = get_global_id(0);
    if (i >= count) return;
    SCENE_INIT;
    Surface sf;
    sf.p = vload3(i, p_in);
    sf.ns = sf.ng = vload3(i, n_in);
    sf.uv = vload2(i, uv_in);
    sf.space = space_in[i];
    sf.material = -1;
    sf.light = -1;
    vstore3(texture_eval(&scene, root, &sf), i, out);
}
#endif

#else
/* Without textures the background is its color. */
inline float3 background_radiance(const SceneData* scene, float3 dir) { return scene->background; }
#endif
