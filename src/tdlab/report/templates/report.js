/* tdlab report: sortable tables, "only differences", open collapsed sections for printing. No network. */
(function () {
  "use strict";
  var collator = new Intl.Collator(undefined, { numeric: true, sensitivity: "base" });
  var status = document.getElementById("sort-status");

  function sortValue(cell, numeric) {
    var value = cell ? cell.getAttribute("data-sort") : null;
    if (value === null || value === "") { return null; }
    return numeric ? parseFloat(value) : value;
  }

  function sortTable(table, header) {
    var column = parseInt(header.getAttribute("data-col"), 10);
    var numeric = header.classList.contains("num");
    var direction = header.getAttribute("aria-sort") === "ascending" ? "descending" : "ascending";
    var sign = direction === "ascending" ? 1 : -1;
    table.querySelectorAll("th[data-col]").forEach(function (other) { other.removeAttribute("aria-sort"); });
    header.setAttribute("aria-sort", direction);
    var body = table.tBodies[0];
    var rows = Array.prototype.slice.call(body.rows);
    rows.sort(function (a, b) {
      var x = sortValue(a.cells[column], numeric), y = sortValue(b.cells[column], numeric);
      if (x === null || y === null) { return (x === null) - (y === null); }  /* missing values last, always */
      return sign * (numeric ? x - y : collator.compare(x, y));
    });
    rows.forEach(function (row) { body.appendChild(row); });
    if (status) { status.textContent = "Sorted by " + header.textContent.trim() + ", " + direction + "."; }
  }

  document.querySelectorAll("table.sortable").forEach(function (table) {
    table.querySelectorAll("th[data-col] button").forEach(function (button) {
      button.addEventListener("click", function () { sortTable(table, button.closest("th")); });
    });
  });

  document.querySelectorAll("input[data-only-differences]").forEach(function (box) {
    var table = document.getElementById(box.getAttribute("aria-controls"));
    box.addEventListener("change", function () { table.classList.toggle("only-differences", box.checked); });
  });

  var opened = [];
  window.addEventListener("beforeprint", function () {
    document.querySelectorAll("details:not([open])").forEach(function (d) { d.open = true; opened.push(d); });
  });
  window.addEventListener("afterprint", function () {
    opened.forEach(function (d) { d.open = false; });
    opened = [];
  });
}());
