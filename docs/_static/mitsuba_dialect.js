// Tabs of the Mitsuba dialect (docs/_ext/mitsuba_dialect.py): one button per .ms-tab, no network.
document.addEventListener("DOMContentLoaded", function () {
  document.querySelectorAll("div.ms-tabs").forEach(function (box) {
    var tabs = Array.prototype.filter.call(box.children, function (c) { return c.classList.contains("ms-tab"); });
    if (tabs.length < 2) return;
    var bar = document.createElement("div");
    bar.className = "ms-tab-bar";
    tabs.forEach(function (tab, i) {
      var label = tab.querySelector("p.ms-tab-label");
      var button = document.createElement("button");
      button.type = "button";
      button.textContent = label ? label.textContent : "tab " + (i + 1);
      button.addEventListener("click", function () {
        tabs.forEach(function (t, j) { t.classList.toggle("active", i === j); });
        bar.querySelectorAll("button").forEach(function (b, j) { b.classList.toggle("active", i === j); });
      });
      bar.appendChild(button);
    });
    box.insertBefore(bar, box.firstChild);
    box.classList.add("scripted");
    bar.firstChild.click();
  });
});
