// Camera uniforms shared by the GL passes.
uniform mat4 u_view;
uniform mat4 u_proj;
uniform vec3 u_eye;
uniform vec3 u_cam_back;     // camera basis: the paper's "view z"
uniform vec3 u_cam_right;
uniform vec3 u_cam_up;
