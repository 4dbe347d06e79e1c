/* The claims ledger's filter (book/booktools/ledger.py writes the form and the rows).
   Each row is a div.ledger-row with data-chapter, data-verdict and data-kind; the form's
   selects name the attribute they filter on (data-filter). A row is shown when it matches
   every select that is not "all"; a chapter whose rows are all hidden hides its heading too.
   Static and offline: no request, no library. */
(function () {
  "use strict";

  function init() {
    var form = document.querySelector("form.ledger-filter");
    if (!form) { return; }
    var rows = Array.prototype.slice.call(document.querySelectorAll("div.ledger-row"));
    var selects = Array.prototype.slice.call(form.querySelectorAll("select[data-filter]"));
    var shown = form.querySelector(".ledger-shown");
    var sections = [];
    rows.forEach(function (row) {
      var section = row.closest("section");
      if (section && sections.indexOf(section) < 0) { sections.push(section); }
    });

    function apply() {
      var wanted = {};
      selects.forEach(function (s) { if (s.value) { wanted[s.getAttribute("data-filter")] = s.value; } });
      var count = 0;
      rows.forEach(function (row) {
        var keep = Object.keys(wanted).every(function (key) { return row.getAttribute("data-" + key) === wanted[key]; });
        row.hidden = !keep;
        if (keep) { count += 1; }
      });
      sections.forEach(function (section) {
        section.hidden = !section.querySelector("div.ledger-row:not([hidden])");
      });
      if (shown) { shown.textContent = count + " of " + rows.length + " rows shown"; }
    }

    selects.forEach(function (s) { s.addEventListener("change", apply); });
    form.addEventListener("submit", function (event) { event.preventDefault(); });
    form.hidden = false;
    apply();
  }

  if (document.readyState === "loading") {
    document.addEventListener("DOMContentLoaded", init);
  } else {
    init();
  }
})();
