# The language room: lexer, parser, checker and reference interpreter.
find_program(RE2C re2c)
set(DPP_LEXER_C "" CACHE FILEPATH
    "A lexer.c generated elsewhere by re2c, for machines without re2c")
if(RE2C)
  add_custom_command(
    OUTPUT ${CMAKE_CURRENT_BINARY_DIR}/lexer.c
    COMMAND ${RE2C} -W -Werror --no-generation-date --no-version
            ${CMAKE_CURRENT_SOURCE_DIR}/lexer.re -o ${CMAKE_CURRENT_BINARY_DIR}/lexer.c
    DEPENDS lexer.re
    COMMENT "re2c lexer.re")
  set(lexer_c ${CMAKE_CURRENT_BINARY_DIR}/lexer.c)
elseif(DPP_LEXER_C)
  set(lexer_c ${DPP_LEXER_C})
else()
  message(FATAL_ERROR "dpp: re2c not found; install it (apt-get install re2c) "
                      "or pass -DDPP_LEXER_C=path/to/lexer.c generated elsewhere")
endif()

add_library(dpp_dsl STATIC
  arena.c source.c diag.c ${lexer_c} parse.c types.c check.c ast_print.c
  interp.c half.c)
target_include_directories(dpp_dsl PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(dpp_dsl PUBLIC m)
