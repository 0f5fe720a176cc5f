// One 2AFC trial: F/ArrowLeft answers "a", J/ArrowRight answers "b" (or click); the form posts once.
(function () {
  "use strict";
  var form = document.getElementById("trial-form");
  if (!form) { return; }
  var rt = document.getElementById("rt");
  var shownAt = performance.now();
  var submitted = false;
  form.addEventListener("submit", function (ev) {
    if (submitted) { ev.preventDefault(); return; }
    submitted = true;
    rt.value = String(Math.round(performance.now() - shownAt));
  });
  function send(choice) {
    if (submitted) { return; }
    var button = document.getElementById("choice-" + choice);
    button.classList.add("picked");
    if (form.requestSubmit) { form.requestSubmit(button); } else { button.click(); }
  }
  document.addEventListener("keydown", function (ev) {
    if (ev.repeat) { return; }
    var k = ev.key;
    if (k === "f" || k === "F" || k === "ArrowLeft") { ev.preventDefault(); send("a"); }
    else if (k === "j" || k === "J" || k === "ArrowRight") { ev.preventDefault(); send("b"); }
  });
})();
