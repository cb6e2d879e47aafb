// Camera uniforms shared by the GL passes.
uniform mat4 u_view;
uniform mat4 u_proj;
uniform vec3 u_eye;
uniform vec3 u_cam_back;     // camera basis: the paper's "view z"
uniform vec3 u_cam_right;
uniform vec3 u_cam_up;
uniform vec4 u_frustum;      // tan(fov_x / 2), tan(fov_y / 2), near, far
uniform ivec2 u_size;        // render-target pixels
