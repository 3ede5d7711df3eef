"""The scene a participant sees: the robot on a checkered ground under a gradient sky.

Two passes per frame: the robot's depth from the sun into a shadow map, then
the robot, the ground and the sky with Blinn-Phong lighting and filtered
shadows. The robot is one static vertex buffer in link frames; a frame uploads
only the link matrices, so the cost per frame does not grow with Python calls.
"""

from __future__ import annotations

import numpy as np

from render.camera import look_at
from render.gl import OffscreenContext, compile_program, vertex_array
from render.meshes import VERTEX_FLOATS, robot_vertices
from sim.model import RobotModel

SUN_DIRECTION = np.array([0.35, 0.55, 1.0]) / np.linalg.norm([0.35, 0.55, 1.0])  # towards the sun
SHADOW_HALF_SIZE_M = 0.6  # the sun's orthographic view around the robot
SHADOW_MAP_SIZE = 1024
GROUND_HALF_SIZE_M = 40.0
CHECKER_M = 0.25
LAYOUT = ((0, 3), (1, 3), (2, 3), (3, 1))

_LIT_VERTEX = """
#version 330 core
layout(location = 0) in vec3 a_position;
layout(location = 1) in vec3 a_normal;
layout(location = 2) in vec3 a_colour;
layout(location = 3) in float a_link;
uniform mat4 u_links[MAX_LINKS];
uniform mat4 u_view_projection;
uniform mat4 u_light_view_projection;
out vec3 v_world;
out vec3 v_normal;
out vec3 v_colour;
out vec4 v_light;
void main() {
    mat4 model = u_links[int(a_link + 0.5)];
    vec4 world = model * vec4(a_position, 1.0);
    v_world = world.xyz;
    v_normal = mat3(model) * a_normal;
    v_colour = a_colour;
    v_light = u_light_view_projection * world;
    gl_Position = u_view_projection * world;
}
"""

_SHADING = """
#version 330 core
in vec3 v_world;
in vec3 v_normal;
in vec3 v_colour;
in vec4 v_light;
out vec4 frag;
uniform sampler2DShadow u_shadow;
uniform vec3 u_sun;
uniform vec3 u_eye;
uniform vec3 u_horizon;
const float SHADOW_TEXEL = 1.0 / SHADOW_MAP_SIZE.0;
const vec3 SKY_AMBIENT = vec3(0.38, 0.42, 0.50);
const vec3 GROUND_AMBIENT = vec3(0.22, 0.20, 0.18);
const float SUN = 0.95;

float lit_fraction(float bias) {
    vec3 p = v_light.xyz / v_light.w * 0.5 + 0.5;
    if (any(lessThan(p, vec3(0.0))) || any(greaterThan(p, vec3(1.0)))) return 1.0;
    // four bilinear comparisons half a texel apart: a 4x4-texel tent at the cost of four taps
    float sum = 0.0;
    for (int i = 0; i < 4; ++i) {
        vec2 offset = (vec2(i & 1, i >> 1) - 0.5) * SHADOW_TEXEL;
        sum += texture(u_shadow, vec3(p.xy + offset, p.z - bias));
    }
    return 0.25 * sum;
}

// display gamma 2 rather than 2.2: a square root is much cheaper than pow in llvmpipe
vec4 display(vec3 linear) {
    return vec4(sqrt(linear), 1.0);
}
"""

_ROBOT_FRAGMENT = _SHADING + """
void main() {
    vec3 n = normalize(v_normal);
    if (!gl_FrontFacing) n = -n;
    float diffuse = max(dot(n, u_sun), 0.0);
    float light = lit_fraction(0.0015 + 0.003 * (1.0 - diffuse));
    vec3 view = normalize(u_eye - v_world);
    float specular = 0.35 * pow(max(dot(n, normalize(u_sun + view)), 0.0), 48.0);
    vec3 ambient = mix(GROUND_AMBIENT, SKY_AMBIENT, 0.5 + 0.5 * n.z);
    frag = display(v_colour * (ambient + SUN * diffuse * light) + specular * light);
}
"""

# the ground is flat: its normal is +z, so the lighting is a constant but for the shadow
_GROUND_FRAGMENT = _SHADING + """
const float CHECKER = CHECKER_M;

// box-filtered checker: 0 or 1 per square, grey where a pixel covers many squares
float checker(vec2 p) {
    vec2 w = fwidth(p) + 1e-4;
    vec2 i = 2.0 * (abs(fract((p - 0.5 * w) * 0.5) - 0.5) - abs(fract((p + 0.5 * w) * 0.5) - 0.5)) / w;
    return 0.5 - 0.5 * i.x * i.y;
}

void main() {
    vec3 albedo = mix(vec3(0.56, 0.58, 0.54), vec3(0.30, 0.33, 0.30), checker(v_world.xy / CHECKER));
    vec3 colour = albedo * (SKY_AMBIENT + SUN * u_sun.z * lit_fraction(0.0015));
    float fog = smoothstep(6.0, 30.0, distance(u_eye, v_world));
    frag = display(mix(colour, u_horizon, fog));
}
"""

_DEPTH_VERTEX = """
#version 330 core
layout(location = 0) in vec3 a_position;
layout(location = 3) in float a_link;
uniform mat4 u_links[MAX_LINKS];
uniform mat4 u_light_view_projection;
void main() {
    gl_Position = u_light_view_projection * u_links[int(a_link + 0.5)] * vec4(a_position, 1.0);
}
"""

_DEPTH_FRAGMENT = """
#version 330 core
void main() {}
"""

_SKY_VERTEX = """
#version 330 core
out vec2 v_ndc;
void main() {
    vec2 corner = vec2((gl_VertexID << 1) & 2, gl_VertexID & 2);
    v_ndc = corner * 2.0 - 1.0;
    gl_Position = vec4(v_ndc, 1.0, 1.0);
}
"""

_SKY_FRAGMENT = """
#version 330 core
in vec2 v_ndc;
out vec4 frag;
uniform mat4 u_inverse_view_projection;
uniform vec3 u_eye;
uniform vec3 u_horizon;
void main() {
    vec4 far = u_inverse_view_projection * vec4(v_ndc, 1.0, 1.0);
    vec3 direction = normalize(far.xyz / far.w - u_eye);
    vec3 zenith = vec3(0.20, 0.38, 0.68);
    vec3 colour = mix(u_horizon, zenith, smoothstep(0.0, 0.5, direction.z));
    frag = vec4(sqrt(colour), 1.0);
}
"""

HORIZON = np.array([0.72, 0.80, 0.88])


def _orthographic(half: float, near: float, far: float) -> np.ndarray:
    return np.array(
        [
            [1.0 / half, 0.0, 0.0, 0.0],
            [0.0, 1.0 / half, 0.0, 0.0],
            [0.0, 0.0, -2.0 / (far - near), -(far + near) / (far - near)],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def _ground_vertices(link_index: int) -> np.ndarray:
    h = GROUND_HALF_SIZE_M
    corners = np.array([[-h, -h, 0], [h, -h, 0], [h, h, 0], [-h, -h, 0], [h, h, 0], [-h, h, 0]], dtype=float)
    rows = np.zeros((6, VERTEX_FLOATS))
    rows[:, :3] = corners
    rows[:, 5] = 1.0
    rows[:, 9] = link_index
    return rows


class SceneRenderer:
    """Draws the robot of one model at given link poses; owns its OSMesa context."""

    def __init__(self, model: RobotModel, width: int, height: int) -> None:
        self.context = OffscreenContext(width, height)
        self.width, self.height = width, height
        GL = self.GL = self.context.GL
        self.link_names, robot = robot_vertices(model)
        self.root_index = self.link_names.index(model.root)
        self.ground_slot = len(self.link_names)  # an identity matrix after the links
        defines = {"MAX_LINKS": str(self.ground_slot + 1), "CHECKER_M": f"{CHECKER_M}", "SHADOW_MAP_SIZE": str(SHADOW_MAP_SIZE)}

        def source(text: str) -> str:
            for key, value in defines.items():
                text = text.replace(key, value)
            return text

        self.robot = compile_program(GL, source(_LIT_VERTEX), source(_ROBOT_FRAGMENT))
        self.ground = compile_program(GL, source(_LIT_VERTEX), source(_GROUND_FRAGMENT))
        self.depth = compile_program(GL, source(_DEPTH_VERTEX), _DEPTH_FRAGMENT)
        self.sky = compile_program(GL, _SKY_VERTEX, _SKY_FRAGMENT)
        self.robot_vao, self.robot_count = vertex_array(GL, robot, LAYOUT), len(robot)
        self.ground_vao = vertex_array(GL, _ground_vertices(self.ground_slot), LAYOUT)
        self.empty_vao = GL.glGenVertexArrays(1)
        self._uniforms = {
            (program, name): GL.glGetUniformLocation(program, name)
            for program in (self.robot, self.ground, self.depth, self.sky)
            for name in (
                "u_links", "u_view_projection", "u_light_view_projection", "u_shadow", "u_sun", "u_eye",
                "u_horizon", "u_inverse_view_projection",
            )
        }  # fmt: skip
        self._make_shadow_map()
        self._links = np.tile(np.eye(4, dtype=np.float32), (self.ground_slot + 1, 1, 1))
        GL.glEnable(GL.GL_DEPTH_TEST)
        GL.glDepthFunc(GL.GL_LEQUAL)

    def _make_shadow_map(self) -> None:
        GL = self.GL
        self.shadow_texture = GL.glGenTextures(1)
        GL.glBindTexture(GL.GL_TEXTURE_2D, self.shadow_texture)
        GL.glTexImage2D(
            GL.GL_TEXTURE_2D, 0, GL.GL_DEPTH_COMPONENT24, SHADOW_MAP_SIZE, SHADOW_MAP_SIZE, 0,
            GL.GL_DEPTH_COMPONENT, GL.GL_FLOAT, None,
        )  # fmt: skip
        for key, value in (
            (GL.GL_TEXTURE_MIN_FILTER, GL.GL_LINEAR),
            (GL.GL_TEXTURE_MAG_FILTER, GL.GL_LINEAR),
            (GL.GL_TEXTURE_WRAP_S, GL.GL_CLAMP_TO_EDGE),
            (GL.GL_TEXTURE_WRAP_T, GL.GL_CLAMP_TO_EDGE),
            (GL.GL_TEXTURE_COMPARE_MODE, GL.GL_COMPARE_REF_TO_TEXTURE),
            (GL.GL_TEXTURE_COMPARE_FUNC, GL.GL_LEQUAL),
        ):
            GL.glTexParameteri(GL.GL_TEXTURE_2D, key, value)
        self.shadow_fbo = GL.glGenFramebuffers(1)
        GL.glBindFramebuffer(GL.GL_FRAMEBUFFER, self.shadow_fbo)
        GL.glFramebufferTexture2D(GL.GL_FRAMEBUFFER, GL.GL_DEPTH_ATTACHMENT, GL.GL_TEXTURE_2D, self.shadow_texture, 0)
        GL.glDrawBuffer(GL.GL_NONE)
        GL.glReadBuffer(GL.GL_NONE)
        if GL.glCheckFramebufferStatus(GL.GL_FRAMEBUFFER) != GL.GL_FRAMEBUFFER_COMPLETE:
            raise RuntimeError("the shadow-map framebuffer is incomplete")
        GL.glBindFramebuffer(GL.GL_FRAMEBUFFER, 0)

    def _matrix(self, program: int, name: str, matrix: np.ndarray) -> None:
        array = np.ascontiguousarray(matrix, dtype=np.float32)
        count = 1 if array.ndim == 2 else len(array)
        self.GL.glUniformMatrix4fv(self._uniforms[program, name], count, True, array)

    def _vector(self, program: int, name: str, vector: np.ndarray) -> None:
        self.GL.glUniform3f(self._uniforms[program, name], *(float(v) for v in vector))

    def draw(self, link_poses: np.ndarray, eye: np.ndarray, view: np.ndarray, projection: np.ndarray) -> np.ndarray:
        """One frame, (height, width, 3) uint8 RGB top row first; link_poses is (links, 4, 4) world."""
        GL = self.GL
        self.context.make_current()  # another renderer in this process may have taken over
        self._links[: self.ground_slot] = link_poses
        centre = link_poses[self.root_index, :3, 3]
        light_view = look_at(centre + 2.0 * SUN_DIRECTION, centre)
        light_view_projection = _orthographic(SHADOW_HALF_SIZE_M, 0.5, 3.5) @ light_view
        view_projection = projection @ view

        GL.glBindFramebuffer(GL.GL_FRAMEBUFFER, self.shadow_fbo)
        GL.glViewport(0, 0, SHADOW_MAP_SIZE, SHADOW_MAP_SIZE)
        GL.glClear(GL.GL_DEPTH_BUFFER_BIT)
        GL.glUseProgram(self.depth)
        self._matrix(self.depth, "u_links", self._links)
        self._matrix(self.depth, "u_light_view_projection", light_view_projection)
        GL.glEnable(GL.GL_POLYGON_OFFSET_FILL)
        GL.glPolygonOffset(1.5, 2.0)
        GL.glBindVertexArray(self.robot_vao)
        GL.glDrawArrays(GL.GL_TRIANGLES, 0, self.robot_count)
        GL.glDisable(GL.GL_POLYGON_OFFSET_FILL)

        GL.glBindFramebuffer(GL.GL_FRAMEBUFFER, 0)
        GL.glViewport(0, 0, self.width, self.height)
        GL.glClear(GL.GL_DEPTH_BUFFER_BIT)

        GL.glActiveTexture(GL.GL_TEXTURE0)
        GL.glBindTexture(GL.GL_TEXTURE_2D, self.shadow_texture)
        for program, vao, count in ((self.robot, self.robot_vao, self.robot_count), (self.ground, self.ground_vao, 6)):
            GL.glUseProgram(program)
            self._matrix(program, "u_links", self._links)
            self._matrix(program, "u_view_projection", view_projection)
            self._matrix(program, "u_light_view_projection", light_view_projection)
            self._vector(program, "u_sun", SUN_DIRECTION)
            self._vector(program, "u_eye", eye)
            self._vector(program, "u_horizon", HORIZON)
            GL.glUniform1i(self._uniforms[program, "u_shadow"], 0)
            GL.glBindVertexArray(vao)
            GL.glDrawArrays(GL.GL_TRIANGLES, 0, count)

        # the sky last, at the far plane, so early depth tests skip every pixel already covered
        GL.glUseProgram(self.sky)
        self._matrix(self.sky, "u_inverse_view_projection", np.linalg.inv(view_projection))
        self._vector(self.sky, "u_eye", eye)
        self._vector(self.sky, "u_horizon", HORIZON)
        GL.glBindVertexArray(self.empty_vao)
        GL.glDrawArrays(GL.GL_TRIANGLES, 0, 3)
        return self.context.read_rgb()

    def free(self) -> None:
        self.context.free()
