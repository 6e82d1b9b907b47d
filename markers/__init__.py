"""deckmark.markers: printable tags, recursive arrays, grids and boards, and the array spec.

One stage per module:

``draw``       a family's code as cells (``tag_cells``) and pixels (``tag_image``), in libapriltag's
               orientation and bit order; ArUco markers as OpenCV draws them.
``spec``       the array spec (``TagPlacement``, ``ArraySpec``, ``load_array_spec``,
               ``save_array_spec``): every tag's family, id, level, sizes and corners in the
               array frame, in the order detectors report them.
``recursive``  tags nested in each other's hole (``recursive_array``, ``nested_fraction``).
``boards``     single tags, grids, bundles, OpenCV ArUco GridBoards and ChArUco boards.
``texture``    rasters of a whole array and the pixel-to-metres matrix (``array_texture``,
               ``array_texture_at``, ``rasterize``).
``paper``      paper sizes: ISO 216 A0-A5, Letter, Legal, Tabloid, custom ``WxH<unit>``.
``pages``      what a printed page holds (paths, marks, Helvetica text), in page metres.
``sheets``     the marker on paper: margins, label, crop marks, tiles with overlap and
               registration crosses, the assembly map (``layout_sheets``).
``printout``   SVG and PDF (vectors) and PNG (at a DPI) at an exact physical size: the bare
               array, and the pages of ``sheets``.
``cli``        ``deckmark markers tag | array ... | show | texture``.
"""
