# The machine model checked by an independent multibody engine (MuJoCo, Debian's libmujoco-dev).
find_package(mujoco REQUIRED)
add_library(ccs_cross_check STATIC mujoco_pkm.cpp)
target_include_directories(ccs_cross_check PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(ccs_cross_check PUBLIC ccs_plant_models ccs_trajectories PRIVATE mujoco::mujoco)
