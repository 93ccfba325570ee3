"""Reading a printed report back, page by page (pypdf): what is on each page and where.

Used by the report tests; ``python tests/pdf_pages.py report/appendix.pdf`` prints the table.
"""
from __future__ import annotations

import sys
from collections import Counter
from dataclasses import dataclass, field

import pypdf

MM = 72 / 25.4
#: The PDF's margins [pt] (the footer sits in the bottom one), as the report prints them.
TOP, BOTTOM = 15 * MM, 17 * MM


def _mul(a, b):
    return [a[0] * b[0] + a[1] * b[2], a[0] * b[1] + a[1] * b[3],
            a[2] * b[0] + a[3] * b[2], a[2] * b[1] + a[3] * b[3],
            a[4] * b[0] + a[5] * b[2] + b[4], a[4] * b[1] + a[5] * b[3] + b[5]]


@dataclass
class Page:
    number: int
    width: float                       # [pt]
    height: float                      # [pt]
    body_text: str = ""                # text above the footer
    footer_text: str = ""
    images: int = 0
    figures: list = field(default_factory=list)       # (width placed [pt], width [pixels])
    lowest: float = 0.0                # lowest content, from the top of the body [pt]
    sizes: Counter = field(default_factory=Counter)   # font size [pt] -> characters

    @property
    def fill(self) -> float:
        """How far down the body the content reaches, 0 (empty) to 1 (full)."""
        return max(0.0, min(1.0, self.lowest / (self.height - TOP - BOTTOM)))


def read(path) -> list[Page]:
    reader = pypdf.PdfReader(str(path))
    pages = []
    for k, pdf_page in enumerate(reader.pages, 1):
        box = pdf_page.mediabox
        page = Page(k, float(box.width), float(box.height))
        body, footer = [], []

        def text(t, cm, tm, font, size, page=page, body=body, footer=footer):
            if not t.strip():
                return
            m = _mul(tm, cm)
            y = page.height - m[5]                 # from the top of the page [pt]
            pt = size * (m[2] ** 2 + m[3] ** 2) ** 0.5
            if y > page.height - BOTTOM:
                footer.append(t)
                return
            body.append(t)
            page.sizes[round(pt, 1)] += len(t.strip())
            page.lowest = max(page.lowest, y - TOP)

        def operator(op, args, cm, tm, page=page, pdf_page=pdf_page):
            if op == b"Do":                         # an image: the unit square through cm
                page.images += 1
                xobject = pdf_page["/Resources"]["/XObject"][args[0]].get_object()
                if xobject.get("/Subtype") == "/Image":
                    page.figures.append((abs(cm[0]), int(xobject["/Width"])))
                bottom = page.height - min(cm[5], cm[5] + cm[3])
                page.lowest = max(page.lowest, min(bottom, page.height - BOTTOM) - TOP)

        pdf_page.extract_text(visitor_text=text, visitor_operand_before=operator)
        page.body_text, page.footer_text = "".join(body), "".join(footer)
        pages.append(page)
    return pages


if __name__ == "__main__":
    for p in read(sys.argv[1]):
        common = p.sizes.most_common(1)[0][0] if p.sizes else 0
        print(f"{p.number:3d}  fill {p.fill:4.2f}  images {p.images}  chars "
              f"{sum(p.sizes.values()):5d}  common size {common:4.1f} pt  "
              f"smallest {min(p.sizes) if p.sizes else 0:4.1f} pt  "
              f"{p.body_text[:50]!r}")
