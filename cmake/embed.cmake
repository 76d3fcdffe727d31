# Writes OUT, a C file defining `const char NAME[]` for each NAME=FILE in
# FILES (a ;-list), each the file's bytes and a terminating NUL: the
# preludes of generated kernels, kept as real headers and compiled on their
# own by the tests, become strings of the compiler.  Run as
#   cmake -DOUT=preludes.c "-DFILES=a=x.h;b=y.h" -P embed.cmake
set(text "/* generated from compiler/prelude/ by cmake/embed.cmake; do not edit */\n")
foreach(pair IN LISTS FILES)
  string(FIND "${pair}" "=" eq)
  string(SUBSTRING "${pair}" 0 ${eq} name)
  math(EXPR from "${eq} + 1")
  string(SUBSTRING "${pair}" ${from} -1 file)
  file(READ "${file}" hex HEX)
  string(REGEX REPLACE "([0-9a-f][0-9a-f])" "0x\\1," bytes "${hex}")
  string(REGEX REPLACE "(0x..,0x..,0x..,0x..,0x..,0x..,0x..,0x..,0x..,0x..,0x..,0x..,0x..,0x..,0x..,0x..,)" "\\1\n    " bytes "${bytes}")
  string(APPEND text "const char ${name}[] = {\n    ${bytes}0};\n")
endforeach()
file(WRITE "${OUT}.tmp" "${text}")
file(COPY_FILE "${OUT}.tmp" "${OUT}" ONLY_IF_DIFFERENT)
