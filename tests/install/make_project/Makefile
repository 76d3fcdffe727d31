# A Makefile project outside dpp's tree that finds an installed dpp through
# pkg-config (PKG_CONFIG_PATH=PREFIX/lib/pkgconfig).  EXTRA: more flags
# (the sanitizers, to load a sanitized libdpp.so).
CFLAGS += -std=c11 -Wall $(shell pkg-config --cflags dpp)
LDLIBS += $(shell pkg-config --libs dpp)

example: ../example.c
	$(CC) $(CFLAGS) $(EXTRA) -o $@ $< $(LDLIBS)
