# Compiles every .java file lcm-gen wrote under SRC into OUT against LCM_JAR (a script because the file list is only
# known after lcm-gen ran).
file(GLOB_RECURSE _java_files ${SRC}/*.java)
execute_process(COMMAND ${JAVAC} -nowarn -cp ${LCM_JAR} -d ${OUT} ${_java_files} RESULT_VARIABLE _rc)
if(NOT _rc EQUAL 0)
  message(FATAL_ERROR "javac failed on the lcm-gen'd Java types (${_rc})")
endif()
