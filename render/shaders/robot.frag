// The lighting was done per vertex (robot.vert): show the side that faces the eye.
in vec3 v_front;
in vec3 v_back;
out vec4 frag;
void main() {
    frag = vec4(gl_FrontFacing ? v_front : v_back, 1.0);
}
