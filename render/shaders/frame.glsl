// What changes per frame and is shared by the scene's programs: one uniform buffer at binding 0, written
// once per frame (render/scene.py `_upload_frame`); row-major, as numpy holds the matrices.
layout(std140, row_major) uniform Frame {
    mat4 u_links[MAX_LINKS];
    mat4 u_view_projection;
    mat4 u_light_view_projection;
    mat4 u_inverse_view_projection;
    vec3 u_eye;
};
