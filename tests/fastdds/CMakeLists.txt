# glo_fastdds_peer: a Fast DDS 2.9 peer of the GLo node suite for the interoperability tests (see
# peer.cpp). Debian: apt-get install libfastrtps-dev libfastcdr-dev fastddsgen cmake.
#
#   cmake -S tests/fastdds -B target/fastdds && cmake --build target/fastdds -j2
#
# (tests/python/fastdds_peer.py does exactly this.) At build time gen_idl.py writes the ROS 2 style
# IDL (`pkg::msg::dds_::Name_`) of the glo_msgs types (from msgs/msg/*.msg) and of the standard ROS
# types they use, and fastddsgen turns each package's IDL into C++ in gen/<pkg>/msg/. fastddsgen
# runs without -typeros2: that flag maps module `pkg::msg` to `pkg::msg::dds_::Name_` itself, and the
# IDL already spells the ROS 2 names, as rosidl's DDS IDL does (with it they would come out
# `pkg::msg::dds_::dds_::Name__`).
cmake_minimum_required(VERSION 3.16)
project(glo_fastdds_peer CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

find_package(fastcdr REQUIRED)
find_package(fastrtps REQUIRED)
find_package(Python3 REQUIRED COMPONENTS Interpreter)
find_program(FASTDDSGEN fastddsgen)
if(NOT FASTDDSGEN)
  message(FATAL_ERROR "fastddsgen not found (Debian: apt-get install fastddsgen)")
endif()

set(REPO_ROOT ${CMAKE_CURRENT_SOURCE_DIR}/../..)
set(GEN_IDL ${CMAKE_CURRENT_SOURCE_DIR}/gen_idl.py)
set(IDL_DIR ${CMAKE_CURRENT_BINARY_DIR}/idl)
set(GEN_DIR ${CMAKE_CURRENT_BINARY_DIR}/gen)
# A new or removed .msg file, or a change to gen_idl.py, reconfigures (the list of types changes).
file(GLOB MSG_FILES CONFIGURE_DEPENDS ${REPO_ROOT}/msgs/msg/*.msg)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${GEN_IDL})

execute_process(
  COMMAND ${Python3_EXECUTABLE} ${GEN_IDL} --list
  OUTPUT_VARIABLE TYPE_LIST
  RESULT_VARIABLE GEN_RC
  ERROR_VARIABLE GEN_ERR
)
if(NOT GEN_RC EQUAL 0)
  message(FATAL_ERROR "gen_idl.py --list failed: ${GEN_ERR}")
endif()
string(STRIP "${TYPE_LIST}" TYPE_LIST)
string(REPLACE "\n" ";" TYPE_LIST "${TYPE_LIST}")  # pkg/msg/Name, one per type

set(GEN_SOURCES)
set(GEN_HEADERS)
set(PACKAGES)
foreach(type IN LISTS TYPE_LIST)
  string(REGEX REPLACE "/.*$" "" pkg ${type})
  list(APPEND PACKAGES ${pkg})
  list(APPEND IDL_${pkg} ${IDL_DIR}/${type}.idl)
  list(APPEND GEN_SOURCES ${GEN_DIR}/${type}.cxx ${GEN_DIR}/${type}PubSubTypes.cxx)
  list(APPEND GEN_HEADERS ${GEN_DIR}/${type}.h ${GEN_DIR}/${type}PubSubTypes.h)
endforeach()
list(REMOVE_DUPLICATES PACKAGES)

# fastddsgen writes into one folder per run: one run per package, into gen/<pkg>/msg.
set(FASTDDSGEN_COMMANDS)
foreach(pkg IN LISTS PACKAGES)
  list(APPEND FASTDDSGEN_COMMANDS
    COMMAND ${CMAKE_COMMAND} -E make_directory ${GEN_DIR}/${pkg}/msg
    COMMAND ${FASTDDSGEN} -replace -cs -I ${IDL_DIR} -d ${GEN_DIR}/${pkg}/msg ${IDL_${pkg}})
endforeach()

add_custom_command(
  OUTPUT ${GEN_SOURCES} ${GEN_HEADERS}
  COMMAND ${Python3_EXECUTABLE} ${GEN_IDL} ${IDL_DIR}
  ${FASTDDSGEN_COMMANDS}
  DEPENDS ${GEN_IDL} ${MSG_FILES}
  COMMENT "gen_idl.py and fastddsgen: ROS 2 type support of ${TYPE_LIST}"
  VERBATIM
)

add_executable(glo_fastdds_peer peer.cpp ${GEN_SOURCES})
target_include_directories(glo_fastdds_peer PRIVATE ${GEN_DIR})
target_link_libraries(glo_fastdds_peer PRIVATE fastrtps fastcdr)
