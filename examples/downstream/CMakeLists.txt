# A project of your own that uses the installed hfvc package:
#   cmake -S examples/downstream -B build-downstream -DCMAKE_PREFIX_PATH="<hfvc prefix>;<pinocchio prefix>"
#   cmake --build build-downstream && build-downstream/hfvc_downstream models/lwr4.urdf
cmake_minimum_required(VERSION 3.22)
project(hfvc_downstream LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
find_package(hfvc 0.1 CONFIG REQUIRED)
add_executable(hfvc_downstream main.cpp)
target_link_libraries(hfvc_downstream PRIVATE hfvc::hfvc)
