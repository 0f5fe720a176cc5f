// Space or Enter starts the trials.
document.addEventListener("keydown", function (ev) {
  if (ev.key === " " || ev.key === "Enter") {
    ev.preventDefault();
    document.getElementById("start").click();
  }
});
