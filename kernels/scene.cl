/* The scene as the kernels see it: the flattened arrays uploaded by pyrt/flatten.py. */

/* The BVH's width is chosen per scene by pyrt/bvh.py (pyrt/flatten.py defines it). */
#ifndef BVH_WIDTH
#define BVH_WIDTH 4
#endif
#if BVH_WIDTH == 4
typedef BVHNode4 BVHNode;
#elif BVH_WIDTH == 8
typedef BVHNode8 BVHNode;
#else
#error "BVH_WIDTH must be 4 or 8"
#endif

typedef struct SceneData {
    __global const Shape* shapes;
    __global const float* corners;   /* BLOCK_ROWS per triangle, in blocks: corner_row */
    __global const float* uvs;       /* 6 per triangle (its corners' u, v), where TRI_HAS_UVS */
    __global const BVHNode* nodes;
    __global const int* primitive_index; /* BVH leaf order -> primitive id */
    __global const Material* materials;
    __global const Light* lights;
    __global const float* alias_probability;
    __global const int* alias_index;
    __global const Medium* media;    /* pyrt/media.py medium_records */
    int shape_count;
    int light_count;
    float3 background;
    float scene_radius;
    /* textures (pyrt/textures.py; unused entries without HAS_TEXTURES) */
    __global const TextureNode* texture_nodes;
    __global const TextureImage* texture_images;
    __global const float4* texels;
    __global const TextureSpace* texture_spaces;
    __global const int* primitive_space; /* shapes, then triangles */
    int background_texture;              /* its root node, -1: the plain background color */
} SceneData;

#ifndef CORNER_BLOCK
#define CORNER_BLOCK 8
#endif
#ifndef BLOCK_ROWS
#define BLOCK_ROWS 13
#endif

/* Triangles are stored in blocks of CORNER_BLOCK (pyrt/flatten.py triangle_blocks), row by row:
 * row 3 k + axis of a block holds that coordinate of corner k of its triangles, so that the
 * triangles of a leaf are tested with vector loads; rows 9 to 12 hold their shading records
 * (pyrt/layout.py TRIANGLE: info, then the three packed corner normals) as bit patterns. Row
 * `row` of triangle t, whose next entries are CORNER_BLOCK apart: */
inline __global const float* corner_row(const SceneData* s, int t, int row) {
    return s->corners + (t / CORNER_BLOCK) * (BLOCK_ROWS * CORNER_BLOCK) + row * CORNER_BLOCK +
           t % CORNER_BLOCK;
}

/* Bytes from the start of triangle first's block to the end of the corners of triangle last's:
 * what a leaf's test reads. */
inline int corner_span(int first, int last) {
    int blocks = last / CORNER_BLOCK - first / CORNER_BLOCK;
    return 4 * CORNER_BLOCK * (BLOCK_ROWS * blocks + 9);
}

/* Corner k (0-2) of triangle t. */
inline float3 triangle_corner(const SceneData* s, int t, int k) {
    __global const float* x = corner_row(s, t, 3 * k);
    return (float3)(x[0], x[CORNER_BLOCK], x[2 * CORNER_BLOCK]);
}

/* The shading record of triangle t: its info word, and corner k's packed normal. */
inline int triangle_info(const SceneData* s, int t) { return as_int(*corner_row(s, t, 9)); }
inline uint triangle_normal(const SceneData* s, int t, int k) {
    return as_uint(*corner_row(s, t, 10 + k));
}

/* The material, or for an emissive triangle its light and the light's material, from a
 * triangle's info word. */
inline void triangle_material(const SceneData* scene, int info, Surface* sf) {
    int index = info & TRI_INDEX_MASK;
    bool emissive = (info & TRI_EMISSIVE) != 0;
    sf->light = emissive ? index : -1;
    sf->material = emissive ? scene->lights[index].material : index;
}

#ifdef HAS_NORMAL_MAPS
/* The tangents of triangle t (edges e1 = p1 - p0, e2 = p2 - p0) for normal and bump maps. With
 * uvs whose differences d1, d2 span an area, the exact derivatives: [e1 e2] = [dpdu dpdv] [d1
 * d2], so dpdu = (d2.y e1 - d1.y e2) / det and dpdv = (d1.x e2 - d2.x e1) / det, det = d1.x
 * d2.y - d1.y d2.x. Without (the anisotropy code's fallback): world x made orthogonal to the
 * normal (frame_from_normal's tangent where x is the normal) and n x it, both the length of
 * e1; the uvs are (0, 0) there, so only positions vary along them. */
inline void triangle_tangents(const SceneData* scene, int t, int info, float3 e1, float3 e2,
                              Surface* sf) {
    if (info & TRI_HAS_UVS) {
        float2 uv0 = vload2(3 * t, scene->uvs);
        float2 d1 = vload2(3 * t + 1, scene->uvs) - uv0, d2 = vload2(3 * t + 2, scene->uvs) - uv0;
        float det = d1.x * d2.y - d1.y * d2.x;
        if (det != 0.0f) {
            sf->dpdu = (d2.y * e1 - d1.y * e2) / det;
            sf->dpdv = (d1.x * e2 - d2.x * e1) / det;
            sf->uv_tangents = 1;
            return;
        }
    }
    Frame f = frame_from_normal_tangent(sf->ng, (float3)(1.0f, 0.0f, 0.0f));
    float len = length(e1);
    sf->dpdu = len * f.t;
    sf->dpdv = len * f.b;
    sf->uv_tangents = 0;
}
#endif

/* Fill in the surface description of a hit found by the traversal. */
inline Surface surface_at(const SceneData* scene, Ray ray, Hit hit) {
    Surface sf;
    sf.p = ray.origin + hit.t * ray.dir;
    if (hit.primitive < scene->shape_count) {
        __global const Shape* s = &scene->shapes[hit.primitive];
        sf.material = s->material;
        sf.light = s->light;
        if (s->type == SHAPE_SPHERE) {
            float3 c = V3(s->center);
            sf.ng = normalize(sf.p - c);
            /* re-project onto the sphere: removes the error of the quadratic's root */
            sf.p = c + s->radius * sf.ng;
#if defined(HAS_ANISOTROPY) || defined(HAS_NORMAL_MAPS)
            sf.dpdu = (float3)(-sf.ng.y, sf.ng.x, 0.0f); /* along u = phi / (2 pi): around world z */
#endif
#ifdef HAS_NORMAL_MAPS
            { /* u = phi / (2 pi) around world z, v = 1 - theta / pi: the unit tangent along u
                 (world x at the poles) times 2 pi r, and along v (towards +z on the meridian,
                 n x the u tangent) times pi r. The uvs of textures come from the point there
                 (kernels/textures.cl), so only the directions and the scale matter. */
                float sin_theta = length(sf.dpdu);
                float3 along = sin_theta > 1e-6f ? sf.dpdu / sin_theta : (float3)(1.0f, 0.0f, 0.0f);
                sf.dpdu = (2.0f * M_PI_F * s->radius) * along;
                sf.dpdv = (M_PI_F * s->radius) * cross(sf.ng, along);
                sf.uv_tangents = 0;
            }
#endif
        } else {
            sf.ng = V3(s->normal);
            float3 c = V3(s->center);
            sf.p -= dot(sf.p - c, sf.ng) * sf.ng; /* re-project onto the plane */
#if defined(HAS_ANISOTROPY) || defined(HAS_NORMAL_MAPS)
            sf.dpdu = V3(s->axis_u);
#endif
#ifdef HAS_NORMAL_MAPS
            sf.dpdv = V3(s->axis_v); /* the quad's (disk's) edges: its uvs come from the point */
            sf.uv_tangents = 0;
#endif
        }
        sf.ns = sf.ng;
#ifdef HAS_TEXTURES
        sf.uv = (float2)(0.0f); /* made from the object space: kernels/textures.cl */
#endif
    }
#ifdef HAS_TRIANGLES /* a scene of analytic shapes compiles no triangle code */
    else {
        int t = hit.primitive - scene->shape_count;
        int info = triangle_info(scene, t);
        triangle_material(scene, info, &sf);
        float3 p0 = triangle_corner(scene, t, 0);
        float3 p1 = triangle_corner(scene, t, 1);
        float3 p2 = triangle_corner(scene, t, 2);
        float b1 = hit.u, b2 = hit.v, b0 = 1.0f - b1 - b2;
        sf.p = b0 * p0 + b1 * p1 + b2 * p2;
        sf.ng = normalize(cross(p1 - p0, p2 - p0));
        sf.ns = sf.ng;
        if (info & TRI_HAS_NORMALS) {
            float3 n = b0 * octahedral_decode(triangle_normal(scene, t, 0)) +
                       b1 * octahedral_decode(triangle_normal(scene, t, 1)) +
                       b2 * octahedral_decode(triangle_normal(scene, t, 2));
            float len = length(n);
            if (len > 0.0f) {
                n /= len;
                /* keep the shading normal in the geometric normal's hemisphere (no black seams) */
                sf.ns = dot(n, sf.ng) >= 0.0f ? n : -n;
            }
        }
#ifdef HAS_TEXTURES
        sf.uv = (float2)(0.0f);
        if (info & TRI_HAS_UVS) {
            sf.uv = b0 * vload2(3 * t, scene->uvs) + b1 * vload2(3 * t + 1, scene->uvs) +
                    b2 * vload2(3 * t + 2, scene->uvs);
        }
#endif
#if defined(HAS_ANISOTROPY) && !defined(HAS_NORMAL_MAPS)
        /* without uvs: world x, projected onto the tangent plane when the frame is built */
        sf.dpdu = (float3)(1.0f, 0.0f, 0.0f);
        if (info & TRI_HAS_UVS) {
            float2 uv0 = vload2(3 * t, scene->uvs);
            sf.dpdu = triangle_dpdu(p1 - p0, p2 - p0, vload2(3 * t + 1, scene->uvs) - uv0,
                                    vload2(3 * t + 2, scene->uvs) - uv0, sf.dpdu);
        }
#endif
#ifdef HAS_NORMAL_MAPS
        triangle_tangents(scene, t, info, p1 - p0, p2 - p0, &sf);
#endif
    }
#endif
#ifdef HAS_TEXTURES
    sf.space = scene->primitive_space[hit.primitive];
    sf.wo = -ray.dir;
#endif
#if defined(HAS_TEX_WIREFRAME) || defined(HAS_TEX_VERTEX_COLOR)
    sf.primitive = hit.primitive;
#endif
#ifdef HAS_TEX_LIGHT_PATH
    sf.path_depth = 0; /* the integrators set the path's (kernels/path.cl, volpath.cl) */
    sf.evaluation = LP_EVAL_HIT;
    sf.ray_kind = 0;
    sf.ray_length = hit.t;
    sf.path_counts = 0u;
#endif
    return sf;
}

#if defined(RAY_BUNDLES) && defined(HAS_TRIANGLES) && !defined(HAS_ANISOTROPY) &&               \
    !defined(HAS_TEXTURES)
/* surface_at's triangle arithmetic lane by lane, bit for bit: its float3 expressions per
 * component (fused multiply-adds where the compiler fuses them there), and its built-ins as
 * PoCL computes them (measured: cross and dot round each product apart, normalize(v) is
 * v * (1 / sqrt(dot(v, v))), length(v) is sqrt(dot(v, v))). */
inline floatb dot_lanes(floatb ax, floatb ay, floatb az, floatb bx, floatb by, floatb bz) {
    floatb x = ax * bx, y = ay * by, z = az * bz;
    return (x + y) + z;
}
inline void normalize_lanes(floatb* x, floatb* y, floatb* z) {
    floatb inv = 1.0f / sqrt_lanes(dot_lanes(*x, *y, *z, *x, *y, *z));
    *x *= inv;
    *y *= inv;
    *z *= inv;
}
/* octahedral_decode (kernels/common.h) */
inline void decode_lanes(uintb word, floatb* x, floatb* y, floatb* z) {
    floatb u = convert_floatb(as_intb(word << 16u) >> 16) * (1.0f / 32767.0f);
    floatb v = convert_floatb(as_intb(word) >> 16) * (1.0f / 32767.0f);
    floatb w = 1.0f - abs_lanes(u) - abs_lanes(v);
    intb fold = w < 0.0f;
    floatb folded_u = (1.0f - abs_lanes(v)) * (u >= 0.0f ? (floatb)(1.0f) : (floatb)(-1.0f));
    floatb folded_v = (1.0f - abs_lanes(u)) * (v >= 0.0f ? (floatb)(1.0f) : (floatb)(-1.0f));
    *x = fold ? folded_u : u;
    *y = fold ? folded_v : v;
    *z = w;
    normalize_lanes(x, y, z);
}

/* surface_at for the hits of the lanes `lanes` (bits), all of triangles, in vector code: the
 * first hits of a bundle (kernels/accumulate.cl). Against surface_at lane by lane: 1.01-1.025x
 * on the 1M-triangle render (16 lanes, one process, same image). */
inline void triangle_surfaces(const SceneData* scene, const Hit* hits, int lanes, Surface* sf) {
    float c_l[9][BUNDLE_RAYS], u_l[BUNDLE_RAYS], v_l[BUNDLE_RAYS];
    int words_l[3][BUNDLE_RAYS];
    int first = 31 - clz(lanes & -lanes);
    for (int k = 0; k < BUNDLE_RAYS; ++k) {
        int lane = (lanes >> k) & 1 ? k : first; /* other lanes repeat one, and are left out */
        __global const float* rows = corner_row(scene, hits[lane].primitive - scene->shape_count, 0);
        for (int r = 0; r < 9; ++r) c_l[r][k] = rows[r * CORNER_BLOCK];
        for (int j = 0; j < 3; ++j) words_l[j][k] = as_int(rows[(10 + j) * CORNER_BLOCK]);
        u_l[k] = hits[lane].u;
        v_l[k] = hits[lane].v;
    }
    floatb c[9];
    for (int r = 0; r < 9; ++r) c[r] = vloadb(0, c_l[r]);
    floatb b1 = vloadb(0, u_l), b2 = vloadb(0, v_l), b0 = 1.0f - b1 - b2;
    floatb p[3], d[3][3], n[3];
    for (int a = 0; a < 3; ++a) p[a] = b0 * c[a] + b1 * c[3 + a] + b2 * c[6 + a];
    /* the geometric normal: normalize(cross(p1 - p0, p2 - p0)) */
    floatb e1x = c[3] - c[0], e1y = c[4] - c[1], e1z = c[5] - c[2];
    floatb e2x = c[6] - c[0], e2y = c[7] - c[1], e2z = c[8] - c[2];
    floatb yz = e1y * e2z, zy = e1z * e2y, zx = e1z * e2x, xz = e1x * e2z;
    floatb xy = e1x * e2y, yx = e1y * e2x;
    floatb gx = yz - zy, gy = zx - xz, gz = xy - yx;
    normalize_lanes(&gx, &gy, &gz);
    /* the shading normal */
    for (int j = 0; j < 3; ++j) {
        decode_lanes(as_uintb(vloadb_int(0, words_l[j])), &d[j][0], &d[j][1], &d[j][2]);
    }
    for (int a = 0; a < 3; ++a) n[a] = b0 * d[0][a] + b1 * d[1][a] + b2 * d[2][a];
    floatb len = sqrt_lanes(dot_lanes(n[0], n[1], n[2], n[0], n[1], n[2]));
    for (int a = 0; a < 3; ++a) n[a] /= len;
    intb front = dot_lanes(n[0], n[1], n[2], gx, gy, gz) >= 0.0f;
    intb unit = len > 0.0f;
    floatb g[3] = {gx, gy, gz};
    float out[9][BUNDLE_RAYS];
    for (int a = 0; a < 3; ++a) {
        vstoreb(p[a], 0, out[a]);
        vstoreb(g[a], 0, out[3 + a]);
        vstoreb(unit ? (front ? n[a] : -n[a]) : g[a], 0, out[6 + a]);
    }
    for (int rest = lanes; rest != 0; rest &= rest - 1) {
        int k = 31 - clz(rest & -rest);
        int info = triangle_info(scene, hits[k].primitive - scene->shape_count);
        triangle_material(scene, info, &sf[k]);
        sf[k].p = (float3)(out[0][k], out[1][k], out[2][k]);
        sf[k].ng = (float3)(out[3][k], out[4][k], out[5][k]);
        sf[k].ns = (info & TRI_HAS_NORMALS) ? (float3)(out[6][k], out[7][k], out[8][k]) : sf[k].ng;
    }
}
#endif

/* Kernel arguments that carry the scene, in the order pyrt/device.py passes them. */
#define SCENE_ARGS                                                                              \
    __global const Shape *shapes, __global const float *corners, __global const float *uvs,     \
        __global const BVHNode *nodes, __global const int *primitive_index,                     \
        __global const Material *materials, __global const Light *lights,                       \
        __global const float *alias_probability, __global const int *alias_index,               \
        __global const Medium *media, int shape_count, int light_count,                         \
        float4 background_radius, __global const TextureNode *texture_nodes,                    \
        __global const TextureImage *texture_images, __global const float4 *texels,             \
        __global const TextureSpace *texture_spaces, __global const int *primitive_space,       \
        int background_texture

#define SCENE_INIT                                                                              \
    SceneData scene;                                                                            \
    scene.shapes = shapes;                                                                      \
    scene.corners = corners;                                                                    \
    scene.uvs = uvs;                                                                            \
    scene.nodes = nodes;                                                                        \
    scene.primitive_index = primitive_index;                                                    \
    scene.materials = materials;                                                                \
    scene.lights = lights;                                                                      \
    scene.alias_probability = alias_probability;                                                \
    scene.alias_index = alias_index;                                                            \
    scene.media = media;                                                                        \
    scene.shape_count = shape_count;                                                            \
    scene.light_count = light_count;                                                            \
    scene.background = background_radius.xyz;                                                  \
    scene.scene_radius = background_radius.w;                                                   \
    scene.texture_nodes = texture_nodes;                                                        \
    scene.texture_images = texture_images;                                                      \
    scene.texels = texels;                                                                      \
    scene.texture_spaces = texture_spaces;                                                      \
    scene.primitive_space = primitive_space;                                                    \
    scene.background_texture = background_texture
