// Relief ray-cast per pixel (vkd20/effects/pixelrelief.py), included by d20.frag under PIXELRELIEF.
//
// The surface is S(u, v) = P(u, v) + s h(u, v) N, as displaced in d20.tese, h the bilinear interpolation of
// the filtered 16-bit map. Along the view ray, d in [0, 1] is the depth below the relief's top plane in units
// of |s|; the surface's depth is D = h for an engraving (s < 0), 1 - h for bumps, and the ray meets the
// surface where D(uv(d)) = d. Cell space: X = uv * size - 0.5, so texel centres are integers and cell c spans
// [c, c + 1]; beyond the outermost centres the cells go on, one texel each, over the clamped edge texels.
//
// Written for llvmpipe, where an `if` does not branch (every lane pays for both sides) and a loop ends once
// all 16 lanes of a 4x4 block are done: one loop whose every turn does the same work, the test in the ray's
// current cell and one node of the quadtree; the root of the hit cell's quadratic once, after it. Before it,
// an engraving's ray that enters a cell of four zero heights is done: blocks of the flat face skip the loop.
// (What each part costs, counted per rasterizer thread: docs/tessellation.md, "Counted per thread".)

// RGBA16_UNORM with a mip chain made on the CPU: level 0 r height, g b its gradient (as displacement's map,
// so the same per-pixel normals), a the least depth of the cell's bilinear patch; level k > 0, a: the least
// depth of the node's children (conservative: every node bounds the cells it spans).
layout(set = 0, binding = 6) uniform sampler2D relief_map;
layout(constant_id = 20) const float PR_SCALE = -0.1;     // s, world units (GPU units here; negative: engraved)
layout(constant_id = 21) const int PR_START_LEVEL = 3;    // the level a ray starts at
layout(constant_id = 22) const int PR_MAX_STEPS = 96;     // loop turns at most
layout(constant_id = 23) const int PR_RIM_RAYS = 0;       // more rays where a rim crosses the pixel: 0 or 4 (main())
const float PR_RIM_JUMP = 4.0;                             // the jump in the hit's distance that is a rim, in pixels
const float PR_RIM_CONTRAST = 0.02;                        // and the least colour step there that shows (linear)

// What the pixel's own ray leaves for main()'s rim test: its hit's distance from the eye, the pixel's width
// across the view ray (world units) and whether the view magnifies the map (a texel wider than a pixel)
float pr_first_distance = 0.0, pr_pixel_width = 0.0;
bool pr_magnified = false;

#if defined(RELIEF_DEPTH_LESS)
layout(depth_less) out float gl_FragDepth;
#elif defined(RELIEF_DEPTH_GREATER)
layout(depth_greater) out float gl_FragDepth;
#endif

struct ReliefHit { vec2 uv; vec3 pos; vec3 normal; float steps; };

const float PR_FAR = 1e30;

// The first t in [0, tmax] where f(t) = a t^2 + b t + c <= 0, given c > 0 and that there is one.
float pr_first_root(float a, float b, float c, float tmax) {
    float t = tmax;
    float disc = b * b - 4.0 * a * c;
    if (abs(a) < 1e-12) {
        t = b < 0.0 ? -c / b : t;
    } else if (disc >= 0.0) {
        float q = -0.5 * (b + (b >= 0.0 ? 1.0 : -1.0) * sqrt(disc));    // the stable pair of roots
        float r1 = q / a, r2 = q != 0.0 ? c / q : r1;
        float lo = min(r1, r2), hi = max(r1, r2);
        t = lo >= 0.0 ? lo : hi >= 0.0 ? hi : t;
    }
    return clamp(t, 0.0, tmax);      // a root there is, whatever rounding says
}

// The four heights at the corners of cell c (clamped to [-1, size - 1]) in one gather:
// x (c, c+1), y (c+1, c+1), z (c+1, c), w c; a cell whose four are 0 is the flat face
vec4 pr_corners(vec2 c, vec2 inv_size) { return textureGather(relief_map, (c + 1.0) * inv_size, 0); }
bool pr_flat(vec4 g) { return max(max(g.x, g.y), max(g.z, g.w)) == 0.0; }

// The ray through the pixel at `offset` pixels from its centre (0: the pixel's own ray, which writes the depth:
// `first`). The frame comes from screen derivatives of the interpolants, the same in every lane of a quad
// whatever a loop around this does.
ReliefHit pixel_relief(vec3 n, vec2 offset, bool first) {
    vec3 dpx = dFdx(fWorldPos), dpy = dFdy(fWorldPos);
    vec2 dux = dFdx(fTexCoord), duy = dFdy(fTexCoord);
    vec3 face_pos = fWorldPos + dpx * offset.x + dpy * offset.y;      // on the face; at the offset to first order
    vec2 face_uv = fTexCoord + dux * offset.x + duy * offset.y;
    ReliefHit r = ReliefHit(face_uv, face_pos, n, 0.0);
    float det = dux.x * duy.y - dux.y * duy.x;
    vec3 pu = vec3(0.0), pv = vec3(0.0);
    if (abs(det) > 1e-20) {
        pu = (dpx * duy.y - dpy * dux.y) / det;       // [Pu Pv] [dux duy] = [dpx dpy], exact on a flat face
        pv = (dpy * dux.x - dpx * duy.x) / det;
    }
    vec3 to_face = face_pos - u.eye.xyz;
    float inv_len = inversesqrt(dot(to_face, to_face));
    vec3 v = to_face * inv_len;
    float vn = min(dot(v, n), -1e-4);                 // edge-on or from behind: the steepest ray there is
    float g11 = dot(pu, pu), g12 = dot(pu, pv), g22 = dot(pv, pv);
    float gdet = g11 * g22 - g12 * g12;
    vec3 vt = v - dot(v, n) * n;
    vec2 rhs = vec2(dot(vt, pu), dot(vt, pv));
    // uv per unit of z (the offset along N): the ray moves (a, b) z / vn in uv
    vec2 duv_dz = gdet > 0.0 ? vec2(g22 * rhs.x - g12 * rhs.y, g11 * rhs.y - g12 * rhs.x) / (gdet * vn) : vec2(0.0);
    float top = max(PR_SCALE, 0.0), height = abs(PR_SCALE);
    // z(d) = top - height d, uv(d) = uv + duv_dz z(d): in cell space X(d) = X0 + dX d
    vec2 size = vec2(textureSize(relief_map, 0)), inv_size = 1.0 / size;
    vec2 X0 = (face_uv + duv_dz * top) * size - 0.5;
    vec2 dX = -duv_dz * height * size;
    vec2 nudge = sign(dX) * (1.0 / 512.0);            // a point on a cell's border belongs to the cell ahead
    vec2 ahead = step(0.0, dX);                       // 1 where the ray moves towards +X
    vec2 inv = mix(vec2(PR_FAR), 1.0 / dX, notEqual(dX, vec2(0.0)));
    int top_level = textureQueryLevels(relief_map) - 1;
    int level = min(PR_START_LEVEL, top_level);
    float d = 0.0;
    bool done = height == 0.0, flat_hit = done;
    // An engraving's ray that starts in a cell whose four heights are 0 is on the face at once: the flat
    // frame's fragment, decided before the loop, which whole blocks of such pixels then skip (a gather
    // instead of the first turn's gather, node fetch and arithmetic).
    vec2 c_entry = clamp(floor(X0 + nudge), vec2(-1.0), size - 1.0);
    flat_hit = flat_hit || (PR_SCALE < 0.0 && pr_flat(pr_corners(c_entry, inv_size)));
    done = flat_hit;
    vec4 quad = vec4(1.0, 0.0, 0.0, 0.0);             // the hit cell's f(t) = z t^2 + y t + x over [0, w]
    int i = 0;
    for (; i < PR_MAX_STEPS && !done; ++i) {
        vec2 X = X0 + dX * d;
        // The ray's cell, and where it leaves it. Beyond the map's last texel centres the cells go on, one
        // texel each, over the clamped sampler's constant edge.
        vec2 cell = floor(X + nudge);
        float exit0 = min((cell.x + ahead.x - X0.x) * inv.x, (cell.y + ahead.y - X0.y) * inv.y);
        vec2 c = clamp(cell, vec2(-1.0), size - 1.0);
        // the exact test: the bilinear patch over the cell, along the ray from d to where it leaves the cell
        vec4 g = pr_corners(c, inv_size);
        vec4 D = PR_SCALE < 0.0 ? g : 1.0 - g;
        vec2 x0 = X - c;
        float k1 = D.z - D.w, k2 = D.x - D.w, k3 = D.w - D.z - D.x + D.y;
        float c0 = D.w + k1 * x0.x + k2 * x0.y + k3 * x0.x * x0.y - d;
        float c1 = k1 * dX.x + k2 * dX.y + k3 * (x0.x * dX.y + x0.y * dX.x) - 1.0;
        float c2 = k3 * dX.x * dX.y;
        float tmax = min(exit0, 1.0) - d;
        // Below the surface at the cell's entry or exit, or at the ray's lowest point over the patch: it
        // meets the patch in this cell (the root itself is solved once, after the loop).
        // (the lowest point: -c1 / 2 c2 inside (0, tmax) and the quadratic's least value c0 - c1^2 / 4 c2 <= 0,
        // tested without a division)
        bool dip = c2 > 0.0 && c1 < 0.0 && -c1 < 2.0 * c2 * tmax && 4.0 * c2 * c0 <= c1 * c1;
        bool found = c0 <= 0.0 || (c2 * tmax + c1) * tmax + c0 <= 0.0 || dip;
        quad = found ? vec4(c0, c1, c2, tmax) : quad;
        flat_hit = found && pr_flat(g);
        // The quadtree: a node whose least depth the ray stays above is passed whole. Done by every ray, also
        // one that just met the surface: a loop of 0 or 1 turns around it, which blocks whose rays all hit
        // could skip, measured slower.
        float scale = uintBitsToFloat(uint(level + 127) << 23u);     // 2^level, exactly, by its exponent
        float iscale = uintBitsToFloat(uint(127 - level) << 23u);
        vec2 lsize = max(floor(size * iscale), vec2(1.0));           // the level's size, as a mip chain's
        vec2 node = clamp(floor(max(cell, vec2(0.0)) * iscale), vec2(0.0), lsize - 1.0);
        float dmin = texelFetch(relief_map, ivec2(node), level).a;
        // where the ray leaves the node; the first and last nodes of a row reach beyond (conservative: the
        // walk then goes on cell by cell)
        float exitL = min(((node.x + ahead.x) * scale - X0.x) * inv.x, ((node.y + ahead.y) * scale - X0.y) * inv.y);
        bool above = d < dmin;
        float next = max(exit0, above ? min(dmin, exitL) : d);
        // met the node's floor inside it: finer; passed over all of it: coarser
        level = clamp(above && dmin >= exitL ? level + 1 : level - 1, 0, top_level);
        done = found || next >= 1.0;
        d = found ? d : next;                           // a hit keeps the cell's entry; the root is after the loop
    }
    // found: d is the hit cell's entry; through the floor: d >= 1; out of steps: where the walk got to
    float hit = min(d, 1.0);
    if (quad.x > 0.0) hit += pr_first_root(quad.z, quad.y, quad.x, quad.w);
    r.steps = float(i);
    float z = top - height * clamp(hit, 0.0, 1.0);
    r.uv = face_uv + duv_dz * z;
    r.pos = face_pos + v * (z / vn);
    // the surface normal at the hit, from the map's gradient, as displacement's per-pixel normals
    // (the bilinear patch's own gradient, at no fetch, was measured: facets, 1.5x the FLIP close up)
    vec2 grad = relief_gradient(textureLod(relief_map, r.uv, 0.0)) * size;     // dh per unit of u and v
    vec3 m = cross(pu + PR_SCALE * grad.x * n, pv + PR_SCALE * grad.y * n);
    float len2 = dot(m, m);
    m = len2 > 0.0 ? m * inversesqrt(len2) : n;
    m = dot(m, n) < 0.0 ? -m : m;                       // a mirrored UV map flips the cross product
    // the depth buffer sees the hit: Vulkan's clip z is [0, 1]; the GL twin's standard depth [-1, 1]
    // Clip space is affine in the point and r.pos - eye = (1 + k) (fWorldPos - eye): the hit's clip z and w
    // from the fragment's own (gl_FragCoord) and the eye's (u.eye_clip, from the CPU: proj * view * eye in
    // the shader, 32 uniform reads, was 0.05x of the flat frame on llvmpipe, which reads uniforms per block)
    float w_face = 1.0 / gl_FragCoord.w;
    float z_face = (u.depth_range.w > 0.5 ? 2.0 * gl_FragCoord.z - 1.0 : gl_FragCoord.z) * w_face;
    float k = (z / vn) * inv_len;
    float ndc = (z_face + k * (z_face - u.eye_clip.z)) / (w_face + k * (w_face - u.eye_clip.w));
    // Where the ray met a cell whose four heights are 0 (the face itself, most of the die), the fragment is
    // the hit: the flat frame's normal and depth exactly (a select: llvmpipe's `if`s do not branch, and a
    // loop of 0 or 1 turns around the work above measured slower than doing it everywhere).
    r.normal = flat_hit ? n : m;
    if (first) {
        gl_FragDepth = flat_hit ? gl_FragCoord.z : u.depth_range.w > 0.5 ? 0.5 * ndc + 0.5 : ndc;
        pr_pixel_width = max(length(dpx - dot(dpx, v) * v), length(dpy - dot(dpy, v) * v));
        pr_magnified = min(length(dux * size), length(duy * size)) < 1.0;
    }
    return r;
}
